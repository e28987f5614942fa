#!/usr/bin/env python3
"""Independent read-back of a drape GLB cache (own GLB/accessor parser, numpy only).

usage: gltf_readback.py SIDECAR.json

Decodes accessors (dense, sparse, bufferView-less), evaluates the morph-weights animation at every
frame time (STEP), reconstructs each morph mesh's points per frame as base + sum(w_i * target_i) and
compares with the points the Rust test wrote (per glTF vertex via the vertex->point map in the
sidecar); checks the skin's joint animation against the poses written. Exit status 1 on mismatch.
"""
import json
import struct
import sys

import numpy as np

COMP = {5126: "<f4", 5125: "<u4", 5123: "<u2", 5121: "u1"}
NCOMP = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}


def load(path):
    b = open(path, "rb").read()
    magic, version, length = struct.unpack_from("<4sII", b, 0)
    assert magic == b"glTF" and version == 2 and length == len(b), "bad GLB header"
    jl, jt = struct.unpack_from("<I4s", b, 12)
    assert jt == b"JSON"
    doc = json.loads(b[20:20 + jl])
    bl, bt = struct.unpack_from("<I4s", b, 20 + jl)
    assert bt == b"BIN\0"
    return doc, b[28 + jl:28 + jl + bl]


def accessor(doc, bin_, i):
    a = doc["accessors"][i]
    n, k = a["count"], NCOMP[a["type"]]
    dt = np.dtype(COMP[a["componentType"]])
    if "bufferView" in a:
        v = doc["bufferViews"][a["bufferView"]]
        off = v.get("byteOffset", 0) + a.get("byteOffset", 0)
        out = np.frombuffer(bin_, dtype=dt, count=n * k, offset=off).reshape(n, k).copy()
    else:
        out = np.zeros((n, k), dtype=dt)
    if "sparse" in a:
        s = a["sparse"]
        iv, vv = doc["bufferViews"][s["indices"]["bufferView"]], doc["bufferViews"][s["values"]["bufferView"]]
        idx = np.frombuffer(bin_, dtype=COMP[s["indices"]["componentType"]], count=s["count"], offset=iv.get("byteOffset", 0))
        val = np.frombuffer(bin_, dtype=dt, count=s["count"] * k, offset=vv.get("byteOffset", 0)).reshape(-1, k)
        assert np.all(np.diff(idx.astype(np.int64)) > 0), "sparse indices not increasing"
        out[idx] = val
    return out


def step_sample(times, values, t):
    i = np.searchsorted(times, t, side="right") - 1
    return values[max(i, 0)]


def main():
    side = json.load(open(sys.argv[1]))
    doc, bin_ = load(side["glb"])
    fails = []
    anim = doc["animations"][0]
    fps = side["fps"]
    times_wanted = np.array([f / fps for f in range(side["frames"])], dtype="<f4")
    blob = np.fromfile(side["binary"], dtype="<f4")
    off = 0
    for m in side["morph"]:
        node = next(i for i, n in enumerate(doc["nodes"]) if n.get("name") == m["name"] and "mesh" in n)
        mesh = doc["meshes"][doc["nodes"][node]["mesh"]]
        prim = mesh["primitives"][0]
        base = accessor(doc, bin_, prim["attributes"]["POSITION"]).astype(np.float64)
        targets = [accessor(doc, bin_, t["POSITION"]).astype(np.float64) for t in prim["targets"]]
        ch = next(c for c in anim["channels"] if c["target"] == {"node": node, "path": "weights"})
        smp = anim["samplers"][ch["sampler"]]
        if smp["interpolation"] != "STEP":
            fails.append(f"{m['name']}: interpolation {smp['interpolation']}")
        times = accessor(doc, bin_, smp["input"])[:, 0]
        if not np.array_equal(times, times_wanted):
            fails.append(f"{m['name']}: keyframe times differ")
        weights = accessor(doc, bin_, smp["output"]).reshape(len(times), len(targets))
        src = np.array(m["vertex_source"])
        tris = accessor(doc, bin_, prim["indices"])[:, 0]
        if not np.array_equal(np.sort(np.unique(tris)), np.arange(len(src))):
            fails.append(f"{m['name']}: index buffer does not use every vertex")
        # The index buffer, mapped back to points (and UVs), must be the fan triangulation of the faces.
        fan_p, fan_c, c = [], [], 0
        for cnt in m["counts"]:
            for k in range(1, cnt - 1):
                fan_c += [c, c + k, c + k + 1]
            c += cnt
        fan_p = np.array(m["indices"])[fan_c]
        if not np.array_equal(src[tris], fan_p):
            fails.append(f"{m['name']}: triangles do not match the faces")
        uv = m.get("uv")
        if uv:
            got_uv = accessor(doc, bin_, prim["attributes"]["TEXCOORD_0"])[tris]
            vals = np.array(uv["values"], dtype="<f4")
            want_uv = vals[np.array(uv["indices"])[fan_c]] if "indices" in uv else vals[fan_p]
            want_uv = np.stack([want_uv[:, 0], np.float32(1) - want_uv[:, 1]], axis=1)
            if not np.array_equal(got_uv, want_uv):
                fails.append(f"{m['name']}: TEXCOORD_0 does not match the UVs (v flipped)")
        n = m["num_points"]
        worst = 0.0
        for f in range(side["frames"]):
            want = blob[off:off + n * 3].reshape(n, 3)[src].astype(np.float64)
            off += n * 3
            w = step_sample(times, weights, times_wanted[f])
            got = base + sum(wi * t for wi, t in zip(w, targets) if wi != 0)
            err = np.abs(got - want).max()
            worst = max(worst, err)
            if err > 1e-6 * max(1.0, np.abs(want).max()):
                fails.append(f"{m['name']} frame {f}: max error {err}")
        m["max_error"] = worst
    sk = side.get("skin")
    if sk:
        skin = doc["skins"][0]
        ibm = accessor(doc, bin_, skin["inverseBindMatrices"])
        if not np.array_equal(ibm, np.array(sk["inverse_bind"], dtype="<f4")):
            fails.append("inverse bind matrices differ")
        poses = np.fromfile(sk["binary"], dtype="<f4").reshape(side["frames"], len(skin["joints"]), 10)
        for j, node in enumerate(skin["joints"]):
            for path, lo, hi in (("translation", 0, 3), ("rotation", 3, 7), ("scale", 7, 10)):
                ch = next(c for c in anim["channels"] if c["target"] == {"node": node, "path": path})
                vals = accessor(doc, bin_, anim["samplers"][ch["sampler"]]["output"])
                if np.abs(vals - poses[:, j, lo:hi]).max() > 1e-6:
                    fails.append(f"joint {j} {path} differs")
        parents = [None] * len(skin["joints"])
        for j, node in enumerate(skin["joints"]):
            for c in doc["nodes"][node].get("children", []):
                parents[skin["joints"].index(c)] = j
        if parents != sk["parents"]:
            fails.append(f"joint hierarchy {parents} != {sk['parents']}")
    print(json.dumps({"ok": not fails, "failures": fails[:20], "morph": [
        {"name": m["name"], "max_error": m.get("max_error")} for m in side["morph"]]}, indent=1))
    sys.exit(0 if not fails else 1)


if __name__ == "__main__":
    main()
