#!/usr/bin/env python3
"""Perturbed variants of DeepMimic humanoid clips, for training-data diversity (issue 15 §1).

usage: perturb_deepmimic.py IN.txt... --out DIR [--variants K] [--seed S] [--first F]
                            [--amplitude LO HI]
       (writes DIR/STEM_pF.txt .. DIR/STEM_p(F+K-1).txt; F defaults to 1)

Each variant keeps the clip's root path and orientation (so it still stands, walks or spins as the
original does) and adds to every joint a smooth random offset: two sinusoids per rotation axis with
random periods (0.7-2.5 s) and phases, so the offset moves the way a different performer's style
would rather than jittering frame to frame, and plays the clip at a random speed (0.8-1.25 x, which
changes the cloth's dynamics). Amplitudes follow the joints' freedom in the clip's own axes (Y up,
X forward, Z lateral: rotation about Z flexes a hip or bends the chest forward, about X abducts,
about Y twists): large in flexion, small in abduction so the legs do not cross. The 1-DoF knees and
elbows stay within their anatomical range (knee -2.3..0 rad, elbow 0..2.5 rad).

`--amplitude LO HI` (off by default) first scales the clip's own joint rotations towards the rest
pose: each limb group (legs, trunk, arms) by its own slowly varying factor in [LO, HI] (a Wave
mapped onto the range), a joint's rotation vector times the factor and a hinge's angle likewise.
The offsets only restyle a performance; the scale makes new ones between it and standing (a run at
half its amplitude strides like a jog, a kick at 0.6 is a knee raise), so the pose space between
the training clips and the rest pose is covered.

A variant belongs to its original's side of the train/validation split (stages' `split_of` strips
the `_pK` suffix as it does `_mirror`), so never perturb a validation motion into training.
Frame layout: dt, root pos 3, root quat 4, chest 4, neck 4, r_hip 4, r_knee 1, r_ankle 4,
r_shoulder 4, r_elbow 1, l_hip 4, l_knee 1, l_ankle 4, l_shoulder 4, l_elbow 1; quaternions w x y z.
"""
import argparse
import json
import math
import os
import random

LAYOUT = [("dt", 1), ("pos", 3), ("root", 4), ("chest", 4), ("neck", 4), ("r_hip", 4), ("r_knee", 1),
          ("r_ankle", 4), ("r_shoulder", 4), ("r_elbow", 1), ("l_hip", 4), ("l_knee", 1), ("l_ankle", 4),
          ("l_shoulder", 4), ("l_elbow", 1)]

# Offset amplitude (rad) about the clip's X (abduction), Y (twist), Z (flexion) axes.
AMPLITUDE = {
    "chest": (0.10, 0.20, 0.15),
    "neck": (0.08, 0.15, 0.10),
    "r_hip": (0.06, 0.10, 0.30),
    "l_hip": (0.06, 0.10, 0.30),
    "r_ankle": (0.05, 0.05, 0.15),
    "l_ankle": (0.05, 0.05, 0.15),
    "r_shoulder": (0.30, 0.25, 0.30),
    "l_shoulder": (0.30, 0.25, 0.30),
}
HINGE = {"r_knee": (0.30, -2.3, 0.0), "l_knee": (0.30, -2.3, 0.0),
         "r_elbow": (0.30, 0.0, 2.5), "l_elbow": (0.30, 0.0, 2.5)}


def qmul(a, b):
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return [aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw]


def from_rotvec(v):
    t = math.sqrt(sum(x * x for x in v))
    if t < 1e-12:
        return [1.0, 0.0, 0.0, 0.0]
    s = math.sin(t / 2) / t
    return [math.cos(t / 2), v[0] * s, v[1] * s, v[2] * s]


def normalised(q):
    n = math.sqrt(sum(x * x for x in q))
    return [x / n for x in q]


class Wave:
    """A smooth random signal in [-1, 1]: the mean of two sinusoids of random period and phase."""

    def __init__(self, rng):
        self.terms = [(rng.uniform(0.7, 2.5), rng.uniform(0, 2 * math.pi)) for _ in range(2)]

    def __call__(self, t):
        return sum(math.sin(2 * math.pi * t / p + ph) for p, ph in self.terms) / len(self.terms)


def to_rotvec(q):
    w, x, y, z = q if q[0] >= 0 else [-c for c in q]
    s = math.sqrt(x * x + y * y + z * z)
    if s < 1e-12:
        return [0.0, 0.0, 0.0]
    t = 2 * math.atan2(s, w)
    return [x / s * t, y / s * t, z / s * t]


# Which factor of `--amplitude` scales a joint.
GROUP = {"chest": "trunk", "neck": "trunk", "r_hip": "legs", "l_hip": "legs", "r_knee": "legs",
         "l_knee": "legs", "r_ankle": "legs", "l_ankle": "legs", "r_shoulder": "arms",
         "l_shoulder": "arms", "r_elbow": "arms", "l_elbow": "arms"}


def split(f):
    parts, i = {}, 0
    for name, n in LAYOUT:
        parts[name] = list(f[i:i + n])
        i += n
    assert i == len(f), f"frame of {len(f)} values, expected {i}"
    return parts


def perturb(frames, rng, amplitude=None):
    speed = rng.uniform(0.8, 1.25)
    waves = {j: [Wave(rng) for _ in range(3)] for j in AMPLITUDE}
    hinge_waves = {j: Wave(rng) for j in HINGE}
    # Drawn after the offsets' waves so that a run without --amplitude makes the files it always has.
    scale_waves = {g: Wave(rng) for g in ("legs", "trunk", "arms")} if amplitude else None
    out, t = [], 0.0
    for f in frames:
        p = split(f)
        p["dt"] = [p["dt"][0] / speed]
        if amplitude:
            lo, hi = amplitude
            k = {g: lo + (hi - lo) * (w(t) + 1) / 2 for g, w in scale_waves.items()}
            for j, g in GROUP.items():
                if j in HINGE:
                    p[j] = [p[j][0] * k[g]]
                else:
                    p[j] = from_rotvec([c * k[g] for c in to_rotvec(p[j])])
        for j, amp in AMPLITUDE.items():
            v = [a * w(t) for a, w in zip(amp, waves[j])]
            p[j] = normalised(qmul(p[j], from_rotvec(v)))
        for j, (amp, lo, hi) in HINGE.items():
            p[j] = [min(hi, max(lo, p[j][0] + amp * hinge_waves[j](t)))]
        out.append([v for name, _ in LAYOUT for v in p[name]])
        t += p["dt"][0]
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("inputs", nargs="+")
    ap.add_argument("--out", required=True)
    ap.add_argument("--variants", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    # A later round of variants numbers on from the last one, so that it never overwrites a file
    # an earlier round (perhaps of another seed) wrote and a data set already simulated.
    ap.add_argument("--first", type=int, default=1)
    ap.add_argument("--amplitude", type=float, nargs=2, metavar=("LO", "HI"))
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    for p in a.inputs:
        stem = os.path.splitext(os.path.basename(p))[0]
        d = json.load(open(p))
        for k in range(a.first, a.first + a.variants):
            rng = random.Random(f"{a.seed}/{stem}/{k}")
            v = dict(d)
            v["Frames"] = perturb(d["Frames"], rng, a.amplitude)
            with open(os.path.join(a.out, f"{stem}_p{k}.txt"), "w") as fh:
                json.dump(v, fh)


if __name__ == "__main__":
    main()
