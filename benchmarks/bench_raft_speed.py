"""RAFT-Stereo frames/s of the network alone (random weights: speed does not depend on them) at a given
resolution, for each preset and number of update iterations, fp16 autocast on CUDA, with and without the
left-right check's second view (batch of 2). Pick the preset that meets 20 frames/s at 1024x768 before
training it.

    python benchmarks/bench_raft_speed.py --size 1024x768 --presets small fast realtime --iters 4 7 12
"""

from __future__ import annotations

import argparse
import time

import torch

from warpsplat.benchmarking import write_results
from warpsplat.cli import image_size
from warpsplat.perception.raft_stereo.config import PRESETS
from warpsplat.perception.raft_stereo.model import RAFTStereo


def fps(model, batch: int, size: tuple, iters: int, device, repeats: int) -> float:
    W, H = size
    x = torch.rand(batch, 3, H, W, device=device) * 255
    for _ in range(2):  # warm-up (cuDNN autotuning)
        model.disparity(x, x, iters=iters)
    if device.type == "cuda":
        torch.cuda.synchronize()
    t = time.perf_counter()
    for _ in range(repeats):
        model.disparity(x, x, iters=iters)
    if device.type == "cuda":
        torch.cuda.synchronize()
    return repeats / (time.perf_counter() - t)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--size", type=image_size, default="1024x768", metavar="WxH", help="(default: %(default)s)")
    p.add_argument("--presets", nargs="+", default=["small", "fast"], choices=sorted(PRESETS), help="(default: %(default)s)")
    p.add_argument("--iters", type=int, nargs="+", default=[4, 7], help="update iterations (default: %(default)s)")
    p.add_argument("--repeats", type=int, default=20, help="timed calls per cell (default: %(default)s)")
    p.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu", help="(default: %(default)s)")
    p.add_argument("--out", default="bench_raft_speed.json", help="(default: %(default)s)")
    args = p.parse_args(argv)
    device = torch.device(args.device)
    torch.backends.cudnn.benchmark = True
    rows = []
    print("| preset | params | iters | frames/s (left only) | frames/s (with left-right check) |\n|---|---|---|---|---|")
    for name in args.presets:
        model = RAFTStereo(PRESETS[name]).to(device).eval()
        n = sum(q.numel() for q in model.parameters())
        for iters in args.iters:
            one, two = (fps(model, b, tuple(args.size), iters, device, args.repeats) for b in (1, 2))
            rows.append({"preset": name, "parameters": n, "iters": iters, "fps": one, "fps_lr_check": two})
            print(f"| {name} | {n / 1e6:.2f} M | {iters} | {one:.1f} | {two:.1f} |", flush=True)
    write_results(args.out, size=args.size, device=str(device), rows=rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
