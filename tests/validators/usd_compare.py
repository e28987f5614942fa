#!/usr/bin/env python3
"""Compare two drape USD caches sample by sample with Pixar's usd-core, bit for bit.

usage: usd_compare.py REFERENCE.usd[c|a] OTHER.usd[c|a] [--frames N]

Opens both stages (one may be a value-clip stage: usd-core resolves the clips), checks that the stage
metadata agree (fps, start and end time codes, up axis, default prim), that the same Mesh prims exist
with the same topology (faceVertexCounts, faceVertexIndices, primvars:st), and that at every frame
from start to end the points, normals, velocities and extent are equal as float32 bit patterns.
Prints a JSON report; exit status 1 on any difference.
"""
import json
import sys

import numpy as np
from pxr import Usd, UsdGeom

ANIMATED = ["points", "normals", "velocities", "extent"]


def bits(v):
    return np.array(v, dtype="<f4").view("<u4")


def main():
    args = sys.argv[1:]
    frames = None
    if "--frames" in args:
        i = args.index("--frames")
        frames = int(args[i + 1])
        del args[i : i + 2]
    ref_path, other_path = args
    diffs = []
    ref, other = Usd.Stage.Open(ref_path), Usd.Stage.Open(other_path)
    if ref is None or other is None:
        print(json.dumps({"error": "a stage did not open"}))
        sys.exit(1)
    for name, get in [
        ("framesPerSecond", lambda s: s.GetFramesPerSecond()),
        ("timeCodesPerSecond", lambda s: s.GetTimeCodesPerSecond()),
        ("startTimeCode", lambda s: s.GetStartTimeCode()),
        ("endTimeCode", lambda s: s.GetEndTimeCode()),
        ("upAxis", lambda s: UsdGeom.GetStageUpAxis(s)),
        ("defaultPrim", lambda s: s.GetDefaultPrim().GetName()),
    ]:
        a, b = get(ref), get(other)
        if a != b:
            diffs.append(f"{name}: {a} vs {b}")
    start, end = int(ref.GetStartTimeCode()), int(ref.GetEndTimeCode())
    times = list(range(start, end + 1))
    if frames is not None and len(times) != frames:
        diffs.append(f"{len(times)} frames, expected {frames}")
    meshes = [p for p in ref.Traverse() if p.GetTypeName() == "Mesh"]
    samples = 0
    for prim in meshes:
        path = prim.GetPath()
        o = other.GetPrimAtPath(path)
        if not o.IsValid() or o.GetTypeName() != "Mesh":
            diffs.append(f"{path}: no Mesh in {other_path}")
            continue
        for attr in ["faceVertexCounts", "faceVertexIndices", "primvars:st", "primvars:st:indices"]:
            a, b = prim.GetAttribute(attr), o.GetAttribute(attr)
            va = a.Get() if a.IsValid() else None
            vb = b.Get() if b.IsValid() else None
            if (va is None) != (vb is None) or (va is not None and not np.array_equal(np.array(va), np.array(vb))):
                diffs.append(f"{path}.{attr} differs")
        for attr in ANIMATED:
            a, b = prim.GetAttribute(attr), o.GetAttribute(attr)
            if not a.IsValid() or a.Get(times[0]) is None:
                if b.IsValid() and b.Get(times[0]) is not None:
                    diffs.append(f"{path}.{attr}: only in {other_path}")
                continue
            for t in times:
                va, vb = a.Get(t), b.Get(t)
                if vb is None:
                    diffs.append(f"{path}.{attr} @ {t}: missing in {other_path}")
                    break
                x, y = bits(va), bits(vb)
                if x.shape != y.shape or not np.array_equal(x, y):
                    n = int((x != y).sum()) if x.shape == y.shape else -1
                    diffs.append(f"{path}.{attr} @ frame {t}: {n} float32 values differ")
                    break
                samples += 1
    report = {
        "reference": ref_path,
        "other": other_path,
        "frames": len(times),
        "meshes": [str(p.GetPath()) for p in meshes],
        "samples_equal": samples,
        "differences": diffs,
    }
    print(json.dumps(report, indent=1))
    sys.exit(1 if diffs or samples == 0 else 0)


if __name__ == "__main__":
    main()
