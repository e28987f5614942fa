"""PyTorch CPU timing of one training step of the pyramid: the reconstruction path of every level
(level encoders on the residual target, template, body and normals; reparameterised latent; level
decoders on the condition code; learned upscalers between levels), masked L2 on the atlas and on every
level, KL at weight 1e-3, backward, Adam at lr 1e-4. The same step as model/benches/forward.rs's
`train_step_time`, which runs this script and prints the burn/PyTorch ratio.

    /tmp/torchvenv/bin/python model/benches/torch_train.py --config small --batch 4 --threads 2 --steps 3

`--config` is a config file or a name under samples/models/ (small, paper). Prints one JSON line:
{"config", "batch", "threads", "s_per_step", "parts": {"forward", "backward", "optimiser"}} (seconds per
step). The modules are the fixture generator's (model/tests/fixtures/make_torch_fixture.py): an
independent PyTorch implementation of DESIGN.md §2 with the authors' layout.
"""

import argparse
import json
import os
import sys
import time

import torch
import torch.nn.functional as F

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "tests", "fixtures"))
from make_torch_fixture import Pyramid  # noqa: E402


def config_path(name):
    if os.path.exists(name):
        return name
    return os.path.join(HERE, "..", "..", "samples", "models", f"{name}.json")


def masked_l2(pred, target, mask):
    """As drape_model::loss::masked_l2: the squared error over the masked pixels' channels."""
    c = pred.shape[1]
    return ((pred - target) * mask).pow(2).sum() / (mask.sum() * c).clamp_min(1.0)


def kl(mean, log_var):
    """KL(q || N(0, I)) summed over the latent, averaged over the batch."""
    return 0.5 * (log_var.exp() + mean.pow(2) - log_var - 1.0).sum() / mean.shape[0]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--config", required=True)
    ap.add_argument("--batch", type=int, default=4)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--steps", type=int, default=3)
    ap.add_argument("--channels-last", action="store_true", help="NHWC memory format for modules and inputs")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    cfg = json.load(open(config_path(a.config)))
    torch.manual_seed(0)
    pyr = Pyramid(cfg).train()  # BatchNorm on batch statistics, as burn's on the autodiff device
    B = a.batch
    H, W = cfg["atlas"]
    # The bench's mask: two atlas halves, each inset by H/16 rows and W/8 columns.
    mask = torch.zeros(B, 1, H, W)
    mask[:, :, H // 16 : H // 2 - H // 16, W // 8 : W - W // 8] = 1
    mask[:, :, H // 2 + H // 16 : H - H // 16, W // 8 : W - W // 8] = 1
    template = torch.randn(B, 3, H, W) * mask  # [B, 3, H, W]
    body = torch.randn(B, 3, H, W) * mask
    normals = torch.randn(B, 3, H, W) * mask
    target = torch.randn(B, 3, H, W) * 0.3 * mask
    if a.channels_last:
        pyr = pyr.to(memory_format=torch.channels_last)
        mask, template, body, normals, target = (
            x.contiguous(memory_format=torch.channels_last) for x in (mask, template, body, normals, target)
        )
    opt = torch.optim.Adam(pyr.parameters(), lr=1e-4)
    res = [tuple(l["resolution"]) for l in cfg["levels"]]

    def down(x, r):
        f = H // r[0]
        return x if f == 1 else F.avg_pool2d(x, f)

    masks = [(down(mask, r) >= 0.5).float() for r in res]  # [B, 1, h, w] per level
    # Box-downscaled level images, made once as the data loader does (LevelImages::downscaled).
    imgs = [tuple(down(x, r) * m for x in (target, template, body, normals)) for r, m in zip(res, masks)]

    def upscale(i, x, m, nm):
        lvl = pyr.levels[i]
        if hasattr(lvl, "upscale_enhancer"):
            x = lvl.upscale_enhancer(x, m)
        return F.interpolate(x, size=nm.shape[2:], mode="bilinear", align_corners=False) * nm

    parts = {"forward": 0.0, "backward": 0.0, "optimiser": 0.0}

    def step():
        t0 = time.perf_counter()
        z_tb = torch.cat([pyr.static_enc(template), pyr.body_enc(body)], 1)
        z_cond = torch.cat([z_tb, pyr.norm_enc(normals)], 1)  # [B, Cc, 8, 4]
        loss, prev, pred = 0.0, None, None
        for i, lvl in enumerate(pyr.levels):
            t, tm, bd, nr = imgs[i]
            resid = t if prev is None else t - prev
            mean, log_var = lvl.encoder(torch.cat([resid, tm, bd, nr], 1))
            z = mean + torch.randn_like(mean) * (0.5 * log_var).exp()
            lo = lvl.decoder(torch.cat([z, z_cond], 1)) * masks[i]
            pred = lo if prev is None else prev + lo
            loss = loss + masked_l2(pred, t, masks[i]) + 1e-3 * kl(mean, log_var)
            prev = upscale(i, pred, masks[i], masks[i + 1]) if i + 1 < len(res) else None
        uv = pred * mask if res[-1] == (H, W) else upscale(len(res) - 1, pred, masks[-1], mask)
        loss = loss + masked_l2(uv, target, mask)
        t1 = time.perf_counter()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        t2 = time.perf_counter()
        opt.step()
        t3 = time.perf_counter()
        parts["forward"] += t1 - t0
        parts["backward"] += t2 - t1
        parts["optimiser"] += t3 - t2
        return float(loss.detach())

    step()  # warm-up
    for k in parts:
        parts[k] = 0.0
    t = time.perf_counter()
    for _ in range(a.steps):
        step()
    s = (time.perf_counter() - t) / a.steps
    print(
        json.dumps(
            {
                "config": cfg["name"],
                "batch": B,
                "threads": a.threads,
                "s_per_step": s,
                "parts": {k: v / a.steps for k, v in parts.items()},
            }
        )
    )


if __name__ == "__main__":
    main()
