#!/usr/bin/env python3
"""Independent cross-check of the caches one `drape run` wrote for the same drape.

usage: drape_outputs_check.py GARMENT.pc2 FRAMES [--usd FILE.usdc|.usda] [--glb FILE.glb] [--body-pc2 FILE]

Reads the PC2 with numpy (the published POINTCACHE2 layout), opens the USD stage with Pixar's usd-core
and runs every registered UsdValidation validator (0 errors), and evaluates the GLB's morph-target
animation with our own accessor parser (gltf_readback.py). The garment's points must agree at every
frame: USD and PC2 bit-exact, GLB within float32 rounding of base + target. With --body-pc2 the USD
and GLB body mesh are checked the same way. Every USD mesh's `velocities` must equal the central
difference of the PC2's points times the stage's timeCodesPerSecond (one-sided at the first and last
frame), and its framesPerSecond must equal timeCodesPerSecond (and --expect-fps when given). Prints a JSON report; exit status 1 on any mismatch.
"""
import argparse
import json
import os
import struct
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from gltf_readback import accessor, load, step_sample  # noqa: E402


def read_pc2(path):
    b = open(path, "rb").read()
    sig, ver, n, start, rate, frames = struct.unpack_from("<12siiffi", b, 0)
    assert sig == b"POINTCACHE2\0" and ver == 1, f"{path}: bad header"
    data = np.frombuffer(b, dtype="<f4", offset=32)
    assert data.size == n * frames * 3, f"{path}: {data.size} floats for {n} points x {frames} frames"
    return data.reshape(frames, n, 3), start, rate


def usd_points(path, prim_path, frames, fails):
    from pxr import Usd, UsdGeom, UsdValidation

    stage = Usd.Stage.Open(path)
    if stage is None:
        fails.append(f"{path}: usd-core cannot open it")
        return None, stage
    mesh = UsdGeom.Mesh.Get(stage, prim_path)
    if not mesh:
        fails.append(f"{path}: no mesh at {prim_path}")
        return None, stage
    attr = mesh.GetPointsAttr()
    start = stage.GetStartTimeCode()
    out = []
    for f in range(frames):
        v = attr.Get(start + f)
        if v is None:
            fails.append(f"{path}: {prim_path} has no points at time {start + f}")
            return None, stage
        out.append(np.array(v, dtype="<f4"))
    return np.stack(out), stage


def usd_velocities(stage, prim_path, points, fails):
    """Largest difference (m/s) between the mesh's velocities and the difference of `points`."""
    from pxr import UsdGeom

    attr = UsdGeom.Mesh.Get(stage, prim_path).GetVelocitiesAttr()
    fps = stage.GetTimeCodesPerSecond()
    start = stage.GetStartTimeCode()
    p = points.astype(np.float64)
    n = len(p)
    worst = 0.0
    for f in range(n):
        v = attr.Get(start + f)
        if v is None:
            fails.append(f"USD {prim_path}: no velocities at time {start + f}")
            return None
        lo, hi = max(f - 1, 0), min(f + 1, n - 1)
        want = (p[hi] - p[lo]) * fps / max(hi - lo, 1)
        got = np.array(v, dtype=np.float64)
        err = np.abs(got - want).max()
        if err > 1e-5 + 1e-6 * np.abs(want).max():
            fails.append(f"USD {prim_path}: velocities at frame {f} differ from the points' difference by {err} m/s")
        worst = max(worst, float(err))
    return worst


def usd_validate(stage, fails):
    from pxr import UsdValidation

    reg = UsdValidation.ValidationRegistry()
    ctx = UsdValidation.ValidationContext(reg.GetOrLoadAllValidators())
    errors = [e for e in ctx.Validate(stage) if e.GetType() == UsdValidation.ValidationErrorType.Error]
    for e in errors:
        fails.append(f"UsdValidation error: {e.GetMessage()}")
    return len(errors)


def glb_points(path, name, frames, fps, fails):
    doc, bin_ = load(path)
    node = next((i for i, n in enumerate(doc["nodes"]) if n.get("name") == name and "mesh" in n), None)
    if node is None:
        fails.append(f"{path}: no mesh node named {name}")
        return None
    prim = doc["meshes"][doc["nodes"][node]["mesh"]]["primitives"][0]
    base = accessor(doc, bin_, prim["attributes"]["POSITION"]).astype(np.float64)
    targets = [accessor(doc, bin_, t["POSITION"]).astype(np.float64) for t in prim["targets"]]
    anim = doc["animations"][0]
    ch = next(c for c in anim["channels"] if c["target"] == {"node": node, "path": "weights"})
    smp = anim["samplers"][ch["sampler"]]
    times = accessor(doc, bin_, smp["input"])[:, 0]
    weights = accessor(doc, bin_, smp["output"]).reshape(len(times), len(targets))
    out = []
    for f in range(frames):
        w = step_sample(times, weights, np.float32(f / fps))
        out.append(base + sum(wi * t for wi, t in zip(w, targets) if wi != 0))
    return np.stack(out)


def glb_vertex_points(path, name, stage, fails):
    """The point each glTF vertex of mesh `name` stands for, where UV seams split points: corner c of the
    glTF triangles is glTF vertex indices[c] and the USD mesh's point faceVertexIndices[c]."""
    from pxr import UsdGeom
    doc, bin_ = load(path)
    node = next(n for n in doc["nodes"] if n.get("name") == name and "mesh" in n)
    prim = doc["meshes"][node["mesh"]]["primitives"][0]
    idx = accessor(doc, bin_, prim["indices"])[:, 0]
    fvi = np.array(UsdGeom.Mesh(stage.GetPrimAtPath(f"/Drape/{name}")).GetFaceVertexIndicesAttr().Get())
    if len(fvi) != len(idx):
        fails.append(f"GLB {name}: {len(idx)} corners, the USD mesh {len(fvi)}")
        return None
    n = int(idx.max()) + 1
    point = np.full(n, -1)
    point[idx] = fvi
    if (point < 0).any() or not np.array_equal(point[idx], fvi):
        fails.append(f"GLB {name}: a glTF vertex stands for two points")
        return None
    return point


def quat_matrix(q):
    x, y, z, w = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def glb_skinned_points(path, name, frames, fps, fails):
    """Points of a skinned mesh per frame, by the glTF 2.0 skinning equations: joint matrix =
    global transform of the joint node (its animated TRS composed up the node tree) x inverse bind."""
    doc, bin_ = load(path)
    node = next((i for i, n in enumerate(doc["nodes"]) if n.get("name") == name and "skin" in n), None)
    if node is None:
        fails.append(f"{path}: no skinned mesh node named {name}")
        return None
    skin = doc["skins"][doc["nodes"][node]["skin"]]
    prim = doc["meshes"][doc["nodes"][node]["mesh"]]["primitives"][0]
    pos = accessor(doc, bin_, prim["attributes"]["POSITION"]).astype(np.float64)
    jidx = accessor(doc, bin_, prim["attributes"]["JOINTS_0"]).astype(np.int64)
    wts = accessor(doc, bin_, prim["attributes"]["WEIGHTS_0"]).astype(np.float64)
    ibm = accessor(doc, bin_, skin["inverseBindMatrices"]).astype(np.float64).reshape(-1, 4, 4).transpose(0, 2, 1)
    parent = {}
    for i, n in enumerate(doc["nodes"]):
        for c in n.get("children", []):
            parent[c] = i
    anim = doc["animations"][0]
    tracks = {}
    for c in anim["channels"]:
        smp = anim["samplers"][c["sampler"]]
        times = accessor(doc, bin_, smp["input"])[:, 0]
        vals = accessor(doc, bin_, smp["output"]).astype(np.float64)
        tracks[(c["target"]["node"], c["target"]["path"])] = (times, vals)
    out = []
    for f in range(frames):
        t = np.float32(f / fps)

        def trs(n):
            nd = doc["nodes"][n]
            T = np.array(nd.get("translation", [0, 0, 0]), dtype=np.float64)
            R = np.array(nd.get("rotation", [0, 0, 0, 1]), dtype=np.float64)
            S = np.array(nd.get("scale", [1, 1, 1]), dtype=np.float64)
            for path_, k in (("translation", 0), ("rotation", 1), ("scale", 2)):
                tr = tracks.get((n, path_))
                if tr is not None:
                    v = step_sample(tr[0], tr[1], t)
                    if k == 0:
                        T = v
                    elif k == 1:
                        R = v / np.linalg.norm(v)
                    else:
                        S = v
            m = np.eye(4)
            m[:3, :3] = quat_matrix(R) * S
            m[:3, 3] = T
            return m

        cache = {}

        def glob(n):
            if n not in cache:
                cache[n] = (glob(parent[n]) if n in parent else np.eye(4)) @ trs(n)
            return cache[n]

        mats = np.stack([glob(j) @ ibm[k] for k, j in enumerate(skin["joints"])])
        hom = np.concatenate([pos, np.ones((len(pos), 1))], axis=1)
        p = np.zeros((len(pos), 3))
        for s in range(4):
            p += wts[:, s:s + 1] * np.einsum("nij,nj->ni", mats[jidx[:, s]], hom)[:, :3]
        out.append(p)
    return np.stack(out)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("pc2")
    ap.add_argument("frames", type=int)
    ap.add_argument("--usd")
    ap.add_argument("--glb")
    ap.add_argument("--body-pc2")
    ap.add_argument("--fps", type=float, default=None)
    ap.add_argument("--expect-fps", type=float, default=None)
    ap.add_argument("--mesh", default="garment", help="the mesh the PC2 holds (body: `drape body pose`)")
    a = ap.parse_args()
    fails = []
    report = {}
    garment, _start, _rate = read_pc2(a.pc2)
    if garment.shape[0] != a.frames:
        fails.append(f"{a.pc2}: {garment.shape[0]} frames, expected {a.frames}")
    fps = a.fps
    meshes = [(a.mesh, garment)]
    if a.body_pc2:
        meshes.append(("body", read_pc2(a.body_pc2)[0]))
    report["points"] = {name: int(m.shape[1]) for name, m in meshes}
    if a.usd:
        for name, want in meshes:
            got, stage = usd_points(a.usd, f"/Drape/{name}", a.frames, fails)
            if got is not None and not np.array_equal(got, want):
                fails.append(f"USD {name}: points differ from the PC2, max {np.abs(got - want).max()}")
            if stage is not None and got is not None:
                report[f"usd_{name}_velocity_max_error"] = usd_velocities(stage, f"/Drape/{name}", want, fails)
        if stage is not None:
            tcps, fps_meta = stage.GetTimeCodesPerSecond(), stage.GetFramesPerSecond()
            report["usd_frames_per_second"] = fps_meta
            if tcps != fps_meta:
                fails.append(f"USD: timeCodesPerSecond {tcps} but framesPerSecond {fps_meta}")
            if a.expect_fps is not None and tcps != a.expect_fps:
                fails.append(f"USD: {tcps} frames per second, expected {a.expect_fps}")
            report["usd_validation_errors"] = usd_validate(stage, fails)
            report["usd_fps"] = stage.GetTimeCodesPerSecond()
            fps = fps or stage.GetTimeCodesPerSecond()
    if a.glb and not fps:
        fails.append("--glb needs --fps or --usd (the GLB keys frames by seconds)")
    elif a.glb:
        doc, _ = load(a.glb)
        for name, want in meshes:
            skinned = any(n.get("name") == name and "skin" in n for n in doc["nodes"])
            if skinned:
                got = glb_skinned_points(a.glb, name, a.frames, fps, fails)
            else:
                got = glb_points(a.glb, name, a.frames, fps, fails)
            if got is None:
                continue
            if got.shape[1] != want.shape[1]:
                # Split at UV seams: compare each glTF vertex with the point it stands for.
                point = glb_vertex_points(a.glb, name, stage, fails) if a.usd else None
                if point is None:
                    fails.append(f"GLB {name}: {got.shape[1]} vertices for {want.shape[1]} points")
                    continue
                want = want[:, point]
                report[f"glb_{name}_split_vertices"] = int(got.shape[1])
            report[f"glb_{name}"] = "skinned" if skinned else "morph targets"
            err = float(np.abs(got - want).max())
            report[f"glb_{name}_max_error"] = err
            if err > 1e-5 * max(1.0, float(np.abs(want).max())):
                fails.append(f"GLB {name}: points differ from the PC2 by {err}")
    report["ok"] = not fails
    report["failures"] = fails[:20]
    print(json.dumps(report, indent=1))
    sys.exit(0 if not fails else 1)


if __name__ == "__main__":
    main()
