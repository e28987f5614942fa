#!/usr/bin/env python3
"""usd-core side of the .usdc cache benchmark (driven by formats/benches/usd_cache.rs).

usage: usd_core_bench.py OUT.usdc FRAMES POINTS NX
       usd_core_bench.py --compare DRAPE.usdc USD_CORE.usdc FRAMES

Generates exactly the frames the Rust bench writes (same float32 operations, so the same bits):
an NX-wide grid of POINTS points, triangles, per frame points = base + dir * t and
normals = n0 + e * t with t = float32(f) * float32(0.001), extent = per-frame min/max. Times only the
USD work (Vt conversion, Set, Save), like the Rust side times only the writer. `--compare` checks that
both files hold bit-identical samples and topology at the first, middle and last frame. Prints one JSON line.
"""
import json
import os
import sys
import time

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, Vt


def data(points, nx):
    i = np.arange(points, dtype=np.int64)
    col, row = (i % nx).astype(np.float32), (i // nx).astype(np.float32)
    base = np.stack([col * np.float32(0.01), row * np.float32(0.01), np.zeros(points, np.float32)], axis=1)
    d = np.stack([((i % 7) - 3).astype(np.float32), ((i % 5) - 2).astype(np.float32), ((i % 3) - 1).astype(np.float32)], axis=1)
    n0 = np.tile(np.array([0.0, 0.0, 1.0], np.float32), (points, 1))
    e = d * np.float32(0.5)
    tris = []
    ny = points // nx
    for r in range(ny - 1):
        for c in range(nx - 1):
            a = r * nx + c
            tris += [a, a + 1, a + nx + 1, a, a + nx + 1, a + nx]
    return base, d, n0, e, np.array(tris, dtype=np.int32)


def frame(base, d, n0, e, f):
    t = np.float32(f) * np.float32(0.001)
    return base + d * t, n0 + e * t


def main():
    out, frames, points, nx = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
    base, d, n0, e, tris = data(points, nx)
    busy = 0.0
    t0 = time.perf_counter()
    stage = Usd.Stage.CreateNew(out)
    stage.SetMetadata("metersPerUnit", 1.0)
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    stage.SetTimeCodesPerSecond(30)
    stage.SetFramesPerSecond(30)
    stage.SetStartTimeCode(0)
    stage.SetEndTimeCode(frames - 1)
    root = UsdGeom.Xform.Define(stage, "/Root")
    stage.SetDefaultPrim(root.GetPrim())
    mesh = UsdGeom.Mesh.Define(stage, "/Root/garment")
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(len(tris) // 3, 3, np.int32)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(tris))
    mesh.CreateSubdivisionSchemeAttr("none")
    pa, na, ea = mesh.CreatePointsAttr(), mesh.CreateNormalsAttr(), mesh.CreateExtentAttr()
    mesh.SetNormalsInterpolation(UsdGeom.Tokens.vertex)
    busy += time.perf_counter() - t0
    for f in range(frames):
        p, n = frame(base, d, n0, e, f)
        ext = np.stack([p.min(axis=0), p.max(axis=0)])
        t1 = time.perf_counter()
        pa.Set(Vt.Vec3fArray.FromNumpy(p), f)
        ea.Set(Vt.Vec3fArray.FromNumpy(ext), f)
        na.Set(Vt.Vec3fArray.FromNumpy(n), f)
        busy += time.perf_counter() - t1
    t1 = time.perf_counter()
    stage.Save()
    busy += time.perf_counter() - t1
    # usd-core does not fsync; drape does. Time the fsync separately for a like-for-like durable number.
    t1 = time.perf_counter()
    fd = os.open(out, os.O_RDONLY)
    os.fsync(fd)
    os.close(fd)
    sync = time.perf_counter() - t1
    import resource

    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps({"usd_core_seconds": busy, "usd_core_fsync_seconds": sync, "usd_core_bytes": os.path.getsize(out),
                      "usd_core_peak_rss_mb": rss,
                      "usd_core_version": list(Usd.GetVersion())}))


def compare(a_path, b_path, frames):
    sa, sb = Usd.Stage.Open(a_path), Usd.Stage.Open(b_path)
    a, b = sa.GetPrimAtPath("/Root/garment"), sb.GetPrimAtPath("/Root/garment")
    same = True
    for f in sorted({0, frames // 2, frames - 1}):
        for name in ("points", "normals", "extent"):
            x = np.array(a.GetAttribute(name).Get(f), np.float32)
            y = np.array(b.GetAttribute(name).Get(f), np.float32)
            same &= x.shape == y.shape and np.array_equal(x.view(np.uint32), y.view(np.uint32))
    same &= list(a.GetAttribute("faceVertexIndices").Get()) == list(b.GetAttribute("faceVertexIndices").Get())
    same &= len(a.GetAttribute("points").GetTimeSamples()) == len(b.GetAttribute("points").GetTimeSamples()) == frames
    print(json.dumps({"same_samples": bool(same)}))


if __name__ == "__main__":
    if sys.argv[1] == "--compare":
        compare(sys.argv[2], sys.argv[3], int(sys.argv[4]))
    else:
        main()
