"""PyTorch CPU timing of the pyramid's sampling path, the same network and shapes as the burn benchmark
(model/benches/forward.rs), which runs this script and prints the burn/PyTorch ratio.

    /tmp/torchvenv/bin/python model/benches/torch_forward.py --config samples/models/paper.json \
        --batch 1 --threads 2 --iters 3

Prints one JSON line per run: {"config", "batch", "threads", "ms_per_frame", "parts": {...}}.
The modules are the fixture generator's (model/tests/fixtures/make_torch_fixture.py): an independent
PyTorch implementation of DESIGN.md §2 with the authors' layout.
"""

import argparse
import json
import os
import sys
import time

import torch
import torch.nn.functional as F

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests", "fixtures"))
from make_torch_fixture import Decoder, Pyramid  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--config", required=True)
    ap.add_argument("--batch", type=int, default=1)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--iters", type=int, default=3)
    ap.add_argument("--channels-last", action="store_true", help="NHWC memory format for modules and inputs")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    cfg = json.load(open(a.config))
    torch.manual_seed(0)
    pyr = Pyramid(cfg).eval()
    vn_dec = Decoder(cfg["vae_norm"]["decoder"]).eval()
    B = a.batch
    H, W = cfg["atlas"]
    mask = torch.zeros(B, 1, H, W)
    mask[:, :, H // 16 : H // 2 - H // 16, W // 8 : W - W // 8] = 1
    mask[:, :, H // 2 + H // 16 : H - H // 16, W // 8 : W - W // 8] = 1
    template = torch.randn(B, 3, H, W) * mask
    body = torch.randn(B, 3, H, W) * mask
    if a.channels_last:
        pyr = pyr.to(memory_format=torch.channels_last)
        vn_dec = vn_dec.to(memory_format=torch.channels_last)
        mask, template, body = (x.contiguous(memory_format=torch.channels_last) for x in (mask, template, body))
    res = [tuple(l["resolution"]) for l in cfg["levels"]]
    masks = [(F.avg_pool2d(mask, H // r[0]) >= 0.5).float() if r[0] != H else mask for r in res]
    lat_c, lh, lw = cfg["latent"]
    vn_c = cfg["vae_norm"]["encoder"]["trunk"]["stages"][-1][0]
    parts = {}

    def timed(name, f):
        t = time.perf_counter()
        y = f()
        parts[name] = parts.get(name, 0.0) + (time.perf_counter() - t) * 1000
        return y

    def run():
        z_tb = timed(
            "conditions", lambda: torch.cat([pyr.static_enc(template), pyr.body_enc(body)], 1)
        )
        eps_n = torch.randn(B, vn_c, lh, lw)
        normals = timed("vae_norm", lambda: vn_dec(torch.cat([eps_n, z_tb], 1)) * mask)
        z_cond = timed("conditions", lambda: torch.cat([z_tb, pyr.norm_enc(normals)], 1))
        out = None
        for i, lvl in enumerate(pyr.levels):
            eps = torch.randn(B, lat_c, lh, lw)
            lo = timed(f"level {i} decoder", lambda: lvl.decoder(torch.cat([eps, z_cond], 1)) * masks[i])
            acc = lo if out is None else out + lo
            if i + 1 < len(res):
                nm = masks[i + 1]
                out = timed(
                    f"level {i} upscaler",
                    lambda: F.interpolate(
                        lvl.upscale_enhancer(acc, masks[i]), size=nm.shape[2:], mode="bilinear", align_corners=False
                    )
                    * nm,
                )
            else:
                out = acc
        return out * mask

    with torch.inference_mode():
        run()  # warm-up
        parts.clear()
        t = time.perf_counter()
        for _ in range(a.iters):
            run()
        ms = (time.perf_counter() - t) * 1000 / a.iters / B
    print(
        json.dumps(
            {
                "config": cfg["name"],
                "batch": B,
                "threads": a.threads,
                "ms_per_frame": ms,
                "parts": {k: v / a.iters / B for k, v in parts.items()},
            }
        )
    )


if __name__ == "__main__":
    main()
