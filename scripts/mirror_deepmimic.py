#!/usr/bin/env python3
"""Left-right mirror of DeepMimic humanoid clips, for training-data diversity (issue 15 §1).

usage: mirror_deepmimic.py IN.txt... --out DIR   (writes DIR/STEM_mirror.txt)

DeepMimic's humanoid is Y up and walks along +X, so its lateral axis is Z: the mirror is z -> -z.
A position (x, y, z) becomes (x, y, -z); a rotation about axis a by angle t becomes a rotation about
the mirrored axis by -t, so the quaternion (w, x, y, z) becomes (w, -x, -y, z); the 1-DoF knees and
elbows turn about Z and keep their angle. Then every right joint trades places with its left twin.
Frame layout: dt, root pos 3, root quat 4, chest 4, neck 4, r_hip 4, r_knee 1, r_ankle 4,
r_shoulder 4, r_elbow 1, l_hip 4, l_knee 1, l_ankle 4, l_shoulder 4, l_elbow 1.
"""
import argparse
import json
import os

LAYOUT = [("dt", 1), ("pos", 3), ("root", 4), ("chest", 4), ("neck", 4), ("r_hip", 4), ("r_knee", 1),
          ("r_ankle", 4), ("r_shoulder", 4), ("r_elbow", 1), ("l_hip", 4), ("l_knee", 1), ("l_ankle", 4),
          ("l_shoulder", 4), ("l_elbow", 1)]


def mirror_frame(f):
    parts, i = {}, 0
    for name, n in LAYOUT:
        parts[name] = f[i:i + n]
        i += n
    assert i == len(f), f"frame of {len(f)} values, expected {i}"
    out = dict(parts)
    out["pos"] = [parts["pos"][0], parts["pos"][1], -parts["pos"][2]]
    for name, n in LAYOUT:
        if n == 4:
            src = name
            if name.startswith("r_"):
                src = "l_" + name[2:]
            elif name.startswith("l_"):
                src = "r_" + name[2:]
            w, x, y, z = parts[src]
            out[name] = [w, -x, -y, z]
        elif n == 1 and name != "dt":
            src = ("l_" + name[2:]) if name.startswith("r_") else ("r_" + name[2:])
            out[name] = list(parts[src])
    return [v for name, _ in LAYOUT for v in out[name]]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("inputs", nargs="+")
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    for p in a.inputs:
        d = json.load(open(p))
        d["Frames"] = [mirror_frame(f) for f in d["Frames"]]
        stem = os.path.splitext(os.path.basename(p))[0]
        with open(os.path.join(a.out, f"{stem}_mirror.txt"), "w") as fh:
            json.dump(d, fh)


if __name__ == "__main__":
    main()
