#!/usr/bin/env python3
"""Random pose tours from DeepMimic humanoid clips, for training-data diversity (issue 15 §1: "static
random poses, blends and perturbations of the clips' poses within joint limits, settled by the
simulator").

usage: random_poses_deepmimic.py IN.txt... --out DIR [--files 8] [--poses 10] [--seed 0]
       (writes DIR/random_poses_SEED_NNN.txt, DeepMimic's format, 30 frames/s)

Each output clip visits `--poses` key poses: per key pose, two upright source frames are drawn from
random clips and blended per limb (legs, trunk and head, arms: one weight each, so a kick's legs can meet
a dance's arms), then every joint is perturbed by a small random rotation. The clip eases from one key
pose to the next over TRANSITION frames (smoothstep, quaternion slerp) and holds each for HOLD frames, so
the simulator settles the cloth on it; all frames are usable training data (the holds static, the eases
slow). The root stays in place (x, z of the first source frame; the data set removes the global
orientation anyway).

Joint limits come from the clips themselves: a 3-DoF joint's rotation from its rest is kept within the
largest angle that joint reaches in any source frame, a knee's or elbow's angle within the range the
clips show. Blends of valid poses stay close to valid; the perturbation is what the limits bound.

Never pass the validation motions (walk, punch): their poses would leak into training. Frame layout as in
mirror_deepmimic.py: dt, root pos 3, root quat 4, chest 4, neck 4, r_hip 4, r_knee 1, r_ankle 4,
r_shoulder 4, r_elbow 1, l_hip 4, l_knee 1, l_ankle 4, l_shoulder 4, l_elbow 1 (quaternions w, x, y, z).
"""
import argparse
import json
import math
import os
import random

LAYOUT = [("dt", 1), ("pos", 3), ("root", 4), ("chest", 4), ("neck", 4), ("r_hip", 4), ("r_knee", 1),
          ("r_ankle", 4), ("r_shoulder", 4), ("r_elbow", 1), ("l_hip", 4), ("l_knee", 1), ("l_ankle", 4),
          ("l_shoulder", 4), ("l_elbow", 1)]
# One blend weight per limb group.
GROUPS = {"legs": ["r_hip", "r_knee", "r_ankle", "l_hip", "l_knee", "l_ankle"],
          "trunk": ["root", "chest", "neck"],
          "arms": ["r_shoulder", "r_elbow", "l_shoulder", "l_elbow"]}
GROUP_OF = {j: g for g, js in GROUPS.items() for j in js}
FPS = 30.0
TRANSITION = 24  # frames of easing between key poses (0.8 s)
HOLD = 12  # frames each key pose is held (0.4 s)
PERTURB_DEG = 10.0  # standard deviation of the per-joint perturbation
UPRIGHT_DEG = 35.0  # source frames whose trunk leans further from vertical are not used


def split(f):
    parts, i = {}, 0
    for name, n in LAYOUT:
        parts[name] = list(f[i:i + n])
        i += n
    if i != len(f):
        raise ValueError(f"frame of {len(f)} values, expected {i}")
    return parts


def join(parts):
    return [v for name, _ in LAYOUT for v in parts[name]]


def qmul(a, b):
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return [aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw]


def qnorm(q):
    n = math.sqrt(sum(v * v for v in q))
    return [v / n for v in q]


def slerp(a, b, t):
    d = sum(x * y for x, y in zip(a, b))
    if d < 0:  # the shorter way round
        b, d = [-v for v in b], -d
    if d > 0.9995:
        return qnorm([x + t * (y - x) for x, y in zip(a, b)])
    th = math.acos(min(1.0, d))
    s = math.sin(th)
    wa, wb = math.sin((1 - t) * th) / s, math.sin(t * th) / s
    return qnorm([wa * x + wb * y for x, y in zip(a, b)])


def angle(q):
    """Rotation angle of a unit quaternion, radians in [0, pi]."""
    return 2 * math.acos(min(1.0, abs(q[0])))


def axis_angle(axis, theta):
    n = math.sqrt(sum(v * v for v in axis)) or 1.0
    s = math.sin(theta / 2)
    return [math.cos(theta / 2)] + [s * v / n for v in axis]


def rotate(q, v):
    """v rotated by unit quaternion q."""
    w, x, y, z = q
    p = qmul(qmul(q, [0.0] + list(v)), [w, -x, -y, -z])
    return p[1:]


def upright(parts):
    up = rotate(parts["root"], [0.0, 1.0, 0.0])
    return math.degrees(math.acos(max(-1.0, min(1.0, up[1])))) <= UPRIGHT_DEG


def limits(frames):
    """Per joint: the largest rotation angle (3-DoF) or the (min, max) angle (1-DoF) in the frames."""
    lim = {}
    for p in frames:
        for name, n in LAYOUT:
            if name in ("dt", "pos", "root"):
                continue
            if n == 4:
                lim[name] = max(lim.get(name, 0.0), angle(qnorm(p[name])))
            else:
                lo, hi = lim.get(name, (math.inf, -math.inf))
                lim[name] = (min(lo, p[name][0]), max(hi, p[name][0]))
    return lim


def key_pose(rng, frames, lim):
    a, b = rng.choice(frames), rng.choice(frames)
    w = {g: rng.random() for g in GROUPS}
    out = {"dt": [1.0 / FPS], "pos": list(a["pos"])}
    for name, n in LAYOUT:
        if name in ("dt", "pos"):
            continue
        t = w[GROUP_OF[name]]
        if n == 4:
            q = slerp(qnorm(a[name]), qnorm(b[name]), t)
            if name != "root":
                axis = [rng.gauss(0, 1) for _ in range(3)]
                q = qnorm(qmul(q, axis_angle(axis, math.radians(rng.gauss(0, PERTURB_DEG)))))
                # Bound the rotation from rest by the joint's largest in the clips: shrink toward rest.
                th, top = angle(q), lim[name]
                if th > top:
                    q = slerp([1.0, 0.0, 0.0, 0.0], q if q[0] >= 0 else [-v for v in q], top / th)
            out[name] = q
        else:
            lo, hi = lim[name]
            v = (1 - t) * a[name][0] + t * b[name][0] + math.radians(rng.gauss(0, PERTURB_DEG))
            out[name] = [min(hi, max(lo, v))]
    # Root height from the blend of the two sources; x, z stay put.
    out["pos"][1] = (1 - w["trunk"]) * a["pos"][1] + w["trunk"] * b["pos"][1]
    return out


def ease(p, q, t):
    s = t * t * (3 - 2 * t)
    out = {"dt": [1.0 / FPS], "pos": [x + s * (y - x) for x, y in zip(p["pos"], q["pos"])]}
    for name, n in LAYOUT:
        if name in ("dt", "pos"):
            continue
        out[name] = slerp(p[name], q[name], s) if n == 4 else [p[name][0] + s * (q[name][0] - p[name][0])]
    return out


def tour(rng, frames, lim, poses):
    keys = [key_pose(rng, frames, lim) for _ in range(poses)]
    x, z = keys[0]["pos"][0], keys[0]["pos"][2]
    for k in keys:
        k["pos"][0], k["pos"][2] = x, z
    out = [keys[0]] * HOLD
    for p, q in zip(keys, keys[1:]):
        out += [ease(p, q, (i + 1) / TRANSITION) for i in range(TRANSITION)]
        out += [q] * HOLD
    return [join(f) for f in out]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("inputs", nargs="+")
    ap.add_argument("--out", required=True)
    ap.add_argument("--files", type=int, default=8)
    ap.add_argument("--poses", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    frames = []
    for path in a.inputs:
        for f in json.load(open(path))["Frames"]:
            try:
                p = split(f)
            except ValueError as e:
                raise SystemExit(f"{path}: {e}")
            if upright(p):
                frames.append(p)
    if not frames:
        raise SystemExit("no upright frames in the inputs")
    lim = limits(frames)
    rng = random.Random(a.seed)
    os.makedirs(a.out, exist_ok=True)
    for i in range(a.files):
        clip = {"Loop": "none", "Frames": tour(rng, frames, lim, a.poses)}
        path = os.path.join(a.out, f"random_poses_{a.seed}_{i:03d}.txt")
        with open(path + ".tmp", "w") as fh:
            json.dump(clip, fh)
        os.replace(path + ".tmp", path)
    print(f"{a.files} clips of {a.poses} key poses ({len(frames)} upright source frames) in {a.out}")


if __name__ == "__main__":
    main()
