#!/usr/bin/env python3
"""Independent check of drape's EXR UV images with the OpenEXR reference library (PyPI `OpenEXR`).

usage: exr_check.py IMAGE.exr EXPECTED.f32 HEIGHT WIDTH

EXPECTED.f32 holds the values drape meant to write: little-endian float32, [H, W, 4] (R, G, B, A).
Checks that every channel is stored as 32-bit float and that the values are bit-identical. Exit 0 and
print "ok" on success; print what differs and exit 1 otherwise.
"""
import sys

import numpy as np
import OpenEXR


def main() -> int:
    path, expected, h, w = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
    want = np.fromfile(expected, dtype="<f4").reshape(h, w, 4)
    with OpenEXR.File(path, separate_channels=True) as f:
        ch = f.channels()
        names = sorted(ch)
        if names != ["A", "B", "G", "R"]:
            print(f"{path}: channels {names}, expected A B G R")
            return 1
        for k, name in enumerate("RGBA"):
            px = ch[name].pixels
            if px.dtype != np.float32:
                print(f"{path}: channel {name} is {px.dtype}, expected float32")
                return 1
            if px.shape != (h, w):
                print(f"{path}: channel {name} has shape {px.shape}, expected {(h, w)}")
                return 1
            got = px.view(np.uint32)
            ref = np.ascontiguousarray(want[:, :, k]).view(np.uint32)
            bad = np.argwhere(got != ref)
            if len(bad):
                y, x = bad[0]
                print(f"{path}: channel {name}: {len(bad)} pixels differ, first at row {y} col {x}: {px[y, x]!r} vs {want[y, x, k]!r}")
                return 1
    print(f"ok {path} {h}x{w} RGBA float32, bit-identical")
    return 0


if __name__ == "__main__":
    sys.exit(main())
