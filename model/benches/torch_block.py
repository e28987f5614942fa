"""PyTorch CPU on the ops of `--example block_parts` (one ConvNeXt block, k7, batch 1), best of 3:
`OMP_WAIT_POLICY=PASSIVE python torch_block.py [THREADS]`."""
import sys
import time

import torch
import torch.nn.functional as F

torch.set_num_threads(int(sys.argv[1]) if len(sys.argv) > 1 else 2)


def best(f):
    f()
    t_best = float("inf")
    for _ in range(3):
        t = time.perf_counter()
        f()
        t_best = min(t_best, time.perf_counter() - t)
    return t_best * 1e3


print("C x H x W        block  dwconv  permute  norm  linear1  gelu  linear2  permute+scale+add  (ms)")
with torch.no_grad():
    for c, h, w in [(32, 512, 256), (64, 256, 128), (128, 128, 64)]:
        dw = torch.nn.Conv2d(c, c, 7, padding=3, groups=c)
        norm = torch.nn.LayerNorm(c, eps=1e-6)
        l1, l2 = torch.nn.Linear(c, 4 * c), torch.nn.Linear(4 * c, c)
        scale = torch.full((c, 1, 1), 1e-6)
        x = torch.randn(1, c, h, w)

        def block():
            y = dw(x).permute(0, 2, 3, 1)
            y = l2(F.gelu(l1(norm(y))))
            return x + y.permute(0, 3, 1, 2) * scale

        d = dw(x)
        cl = d.permute(0, 2, 3, 1)
        n = norm(cl)
        a = l1(n)
        g = F.gelu(a)
        b = l2(g)
        times = [best(block), best(lambda: dw(x)), best(lambda: d.permute(0, 2, 3, 1).contiguous()),
                 best(lambda: norm(cl)), best(lambda: l1(n)), best(lambda: F.gelu(a)), best(lambda: l2(g)),
                 best(lambda: x + b.permute(0, 3, 1, 2) * scale)]
        print(f"{c:>3} x {h:>3} x {w:>3}  " + " ".join(f"{t:7.1f}" for t in times))
