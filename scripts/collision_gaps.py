#!/usr/bin/env python3
"""The garment-to-body gap that `drape train --collision` acts on, measured on a built training set.

Per garment, over the garment mask of evenly spaced frames of each item: the posed gap
d = (x - b)·n (mm) of a canonical garment point x from the pixel's body contact plane (b, n: the
posed body's tangent plane nearest the simulated cloth, unposed into the pixel's frame; pixels with
no body within reach are left out), for the simulated target and for the skinned template (the
baseline), with the share of pixels inside the body (d < 0) and within the 4 mm margin. Reads the
v3 layout of stages/src/training_set.rs (garments/NAME.img: template 3, mask 1 as f32; items/ID.img
per frame: target, normals, contact offset, contact normal 3 each as f16, body 3 as f32).

    python3 scripts/collision_gaps.py DATA [--split val|train] [--frames-per-item N]
"""
import argparse, json, os
import numpy as np

ap = argparse.ArgumentParser()
ap.add_argument("data")
ap.add_argument("--split", default="val")
ap.add_argument("--frames-per-item", type=int, default=20)
a = ap.parse_args()
index = json.load(open(os.path.join(a.data, "index.json")))
assert index["version"] == 3, "a v3 training set"
h, w = index["atlas"]
hw = h * w
fb = hw * (12 * 2 + 3 * 4)
def stats(name, d):
    q = np.percentile(d, [1, 5, 50, 95])
    print(f"| {name} | {(d < 0).mean()*100:.2f} | {(d < 4).mean()*100:.1f} | {q[0]:.1f} | {q[1]:.1f} | {q[2]:.1f} | {q[3]:.1f} |")
print(f"split {a.split}, {a.frames_per_item} frames per item")
print("| what | inside % | within 4 mm % | p1 mm | p5 mm | median mm | p95 mm |")
print("|---|---|---|---|---|---|---|")
for gi, g in enumerate(index["garments"]):
    v = np.fromfile(os.path.join(a.data, g["image"]), dtype="<f4")
    tmpl, mask = v[:3*hw].reshape(3, hw), v[3*hw:] > 0.5
    sim, base = [], []
    for it in index["items"]:
        if it["garment"] != gi or it["split"] != a.split:
            continue
        raw = np.fromfile(os.path.join(a.data, it["file"]), dtype=np.uint8)
        for f in np.linspace(0, it["frames"] - 1, min(a.frames_per_item, it["frames"])).astype(int):
            half = raw[f*fb:f*fb + 12*hw*2].view("<f2").astype(np.float32).reshape(12, hw)
            off, point, normal = half[0:3], tmpl + half[6:9], half[9:12]
            keep = mask & ((normal ** 2).sum(0) > 1e-4)
            gap = lambda x: ((x - point) * normal).sum(0)[keep] * 1000.0
            sim.append(gap(tmpl + off))
            base.append(gap(tmpl))
    if sim:
        stats(f"{g['name']} simulation", np.concatenate(sim))
        stats(f"{g['name']} skinned template", np.concatenate(base))
