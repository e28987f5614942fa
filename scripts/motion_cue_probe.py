#!/usr/bin/env python3
"""How much the motion cues can explain beyond the body image: data-only maps, no network.

usage: motion_cue_probe.py DATA GARMENT   (DATA: a `drape dataset build` folder with .cues files)

For every frame of GARMENT, the target offset image box-downscaled to level 0 (64x32, masked pixels)
is regressed on the body condition image (16x8, 384 numbers) alone and with the frame's motion cues
(drape_body::motion_cues, 27 numbers), by a ridge map and by ridge on 3,000 random Fourier features
(a kernel map); fitted on the training split, scored on the validation split as the RMS per-pixel
distance in mm. Session 16 (notes/training.md): with the cues the kernel map's validation error is
10-12 % lower on trousers and shorts, and 1-3 % on the t-shirt.
"""
import json
import sys

import numpy as np

data, garment = sys.argv[1], sys.argv[2]
idx = json.load(open(f"{data}/index.json"))
H, W = idx["atlas"]
hw = H * W
gi = [g["name"] for g in idx["garments"]].index(garment)
gimg = np.fromfile(f"{data}/garments/{garment}.img", dtype="<f4")
mask = gimg[3 * hw:4 * hw].reshape(H, W)


def box(a, f):
    s = a.shape
    return a.reshape(*s[:-2], s[-2] // f, f, s[-1] // f, f).mean(axis=(-3, -1))


m0 = box(mask, 4) > 0.5
X_body, X_cues, Y = {"train": [], "val": []}, {"train": [], "val": []}, {"train": [], "val": []}
for it in idx["items"]:
    if it["garment"] != gi:
        continue
    n = it["frames"]
    raw = np.fromfile(f"{data}/{it['file']}", dtype=np.uint8).reshape(n, hw * 36)
    half = raw[:, :hw * 24].view("<f2").reshape(n, 12, H, W)
    body = raw[:, hw * 24:].view("<f4").reshape(n, 3, H, W)
    cues = np.fromfile(f"{data}/items/{it['id']}.cues", dtype="<f4").reshape(n, -1)
    X_body[it["split"]].append(box(body, 16).reshape(n, -1))
    X_cues[it["split"]].append(cues)
    Y[it["split"]].append(box(half[:, 0:3].astype(np.float32), 4)[:, :, m0].reshape(n, -1))
X_body, X_cues, Y = ({k: np.concatenate(v) for k, v in d.items()} for d in (X_body, X_cues, Y))


def rms(p, y):
    return 1000 * np.sqrt(((p - y) ** 2).reshape(len(y), 3, -1).sum(1).mean())


def fit(xtr, xva, lam, features=None):
    mu, sd = xtr.mean(0), xtr.std(0) + 1e-6
    a, b = (xtr - mu) / sd, (xva - mu) / sd
    if features is not None:
        w, c = features(a.shape[1])
        a, b = np.c_[np.cos(a @ w + c), a], np.c_[np.cos(b @ w + c), b]
    a, b = np.c_[a, np.ones(len(a))], np.c_[b, np.ones(len(b))]
    coef = np.linalg.solve(a.T @ a + lam * np.eye(a.shape[1]), a.T @ Y["train"])
    return rms(a @ coef, Y["train"]), rms(b @ coef, Y["val"])


def fourier(d, gamma=0.05, n=3000):
    rng = np.random.default_rng(0)
    return rng.normal(size=(d, n)) * gamma, rng.uniform(0, 2 * np.pi, n)


print(f"{garment}: {len(Y['train'])} training, {len(Y['val'])} validation frames; "
      f"template (zero offset) val {rms(0 * Y['val'], Y['val']):.2f} mm")
for name, xs in [("body image", lambda s: X_body[s]), ("body image + cues", lambda s: np.c_[X_body[s], X_cues[s]])]:
    for kind, feats, lam in [("ridge", None, 100.0), ("kernel", fourier, 100.0)]:
        tr, va = fit(xs("train"), xs("val"), lam, feats)
        print(f"  {name:18s} {kind:6s}: train {tr:6.2f} mm, val {va:6.2f} mm")
