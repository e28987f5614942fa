"""PyTorch CPU on the layers of `--example upscaler_conv` (the paper's 256-level upscaler, k5 at
256x128, batch 1), best of 3: `OMP_WAIT_POLICY=PASSIVE python torch_conv.py [THREADS [H W]]`."""
import sys
import time

import torch

threads = int(sys.argv[1]) if len(sys.argv) > 1 else 2
h, w = (int(sys.argv[2]), int(sys.argv[3])) if len(sys.argv) > 3 else (256, 128)
torch.set_num_threads(threads)
total = 0.0
print(f"layer at {h}x{w}  GFLOP   torch ms (GFLOP/s), {threads} threads")
for cin, cout in [(3, 256), (256, 128), (128, 64), (64, 32), (32, 3)]:
    conv = torch.nn.Conv2d(cin, cout, 5, padding=2)
    x = torch.randn(1, cin, h, w)
    with torch.no_grad():
        conv(x)
        best = float("inf")
        for _ in range(3):
            t = time.perf_counter()
            conv(x)
            best = min(best, time.perf_counter() - t)
    gflop = 2 * cin * cout * 25 * h * w / 1e9
    total += best
    print(f"{cin:>3}->{cout:<3} k5      {gflop:6.2f}  {best * 1e3:8.1f} ({gflop / best:5.1f})")
print(f"whole upscaler: torch {total * 1e3:.1f} ms")
