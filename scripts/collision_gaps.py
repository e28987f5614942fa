#!/usr/bin/env python3
"""The garment-to-body gap that `drape train --collision` acts on, measured on a built training set.

Per garment: the gap d = (x - b)·n (mm) between the garment point x and the rest body point b of the
same atlas pixel along the body's outward normal n, over the garment mask, for the template (the
skinned-template baseline's canonical shape) and for the simulated targets (canonical), with the
share of pixels inside the body (d < 0) and within the paper's 4 mm margin. Reads the v2 layout of
stages/src/training_set.rs (garments/NAME.img: template 3, mask 1, rest body 3, normals 3, f32;
items/ID.img per frame: target 3 + normals 3 as f16, body 3 as f32).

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
h, w = index["atlas"]
hw = h * w
def stats(name, d):
    q = np.percentile(d, [1, 5, 50, 95])
    print(f"| {name} | {(d < 0).mean()*100:.2f} | {(d < 4).mean()*100:.1f} | {q[0]:.1f} | {q[1]:.1f} | {q[2]:.1f} | {q[3]:.1f} |")
print("| what | inside % | within 4 mm % | p1 mm | p5 mm | median mm | p95 mm |")
print("|---|---|---|---|---|---|---|")
for gi, g in enumerate(index["garments"]):
    v = np.fromfile(os.path.join(a.data, g["image"]), dtype="<f4")
    assert v.size == 10 * hw, f"{g['image']}: not a v2 garment image"
    tmpl, mask = v[:3*hw].reshape(3, hw), v[3*hw:4*hw] > 0.5
    rest, nrm = v[4*hw:7*hw].reshape(3, hw), v[7*hw:].reshape(3, hw)
    gap = lambda x: ((x - rest) * nrm).sum(0)[mask] * 1000.0
    stats(f"{g['name']} template", gap(tmpl))
    ds = []
    fb = hw * (6 * 2 + 3 * 4)
    for it in index["items"]:
        if it["garment"] != gi or it["split"] != a.split:
            continue
        raw = np.fromfile(os.path.join(a.data, it["file"]), dtype=np.uint8)
        for f in np.linspace(0, it["frames"] - 1, min(a.frames_per_item, it["frames"])).astype(int):
            off = raw[f*fb:f*fb + 3*hw*2].view("<f2").astype(np.float32).reshape(3, hw)
            ds.append(gap(tmpl + off))
    if ds:
        stats(f"{g['name']} simulation ({a.split})", np.concatenate(ds))
