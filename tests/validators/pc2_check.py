#!/usr/bin/env python3
"""Independent PC2 / PC16 reference (struct + numpy, following the published POINTCACHE2 layout, as in
the CLOTH3D starter kit's readPC2).

usage: pc2_check.py read FILE.pc2 EXPECTED.bin NUM_POINTS NUM_FRAMES START_FRAME
         checks every header field and every float32 against EXPECTED.bin ([frames][points][3] f32 LE)
       pc2_check.py write16 OUT.pc16 NUM_POINTS NUM_FRAMES
         writes a .pc16 whose values are ((i % 17) - 8) / 8 + f / 16 (exact in float16), start 3, rate 1
"""
import struct
import sys

import numpy as np


def read(path, expected, n, frames, start):
    b = open(path, "rb").read()
    sign, version, npts, sf, rate, ns = struct.unpack_from("<12siiffi", b, 0)
    fails = []
    if sign != b"POINTCACHE2\0":
        fails.append(f"signature {sign!r}")
    if version != 1:
        fails.append(f"version {version}")
    if (npts, ns) != (n, frames):
        fails.append(f"counts {npts} points {ns} samples")
    if sf != start or rate != 1.0:
        fails.append(f"startFrame {sf} sampleRate {rate}")
    if len(b) != 32 + n * frames * 12:
        fails.append(f"length {len(b)}")
    data = np.frombuffer(b, dtype="<f4", offset=32)
    want = np.fromfile(expected, dtype="<f4")
    if not np.array_equal(data.view("<u4"), want.view("<u4")):
        fails.append("samples differ")
    print({"ok": not fails, "failures": fails})
    sys.exit(1 if fails else 0)


def write16(path, n, frames):
    i = np.arange(n * 3)
    with open(path, "wb") as f:
        f.write(struct.pack("<12siiffi", b"POINTCACHE2\0", 1, n, 3.0, 1.0, frames))
        for fr in range(frames):
            f.write((((i % 17) - 8) / 8 + fr / 16).astype("<f2").tobytes())


if __name__ == "__main__":
    if sys.argv[1] == "read":
        read(sys.argv[2], sys.argv[3], int(sys.argv[4]), int(sys.argv[5]), float(sys.argv[6]))
    else:
        write16(sys.argv[2], int(sys.argv[3]), int(sys.argv[4]))
