"""The D-SSIM term's forward and backward: the one-pass SSIM (warpsplat.mapping.ssim: five moments in
one blur batch, the gradient written out) against the SSIM it replaced (two blur batches, autograd
through every operation; reproduced below as it was at commit b508ee4), side by side in one run.

Per image size: milliseconds per call of forward alone and of forward + backward (to the rendered
image), the fastest of the repeats with the two taking turns call by call, their ratio previous /
one-pass, the largest difference of the two values and gradients; on
CUDA also the peak memory of a forward + backward. CUDA timings are synchronised per repeat.

    python benchmarks/bench_ssim.py                          # CPU: 128x96, 256x192
    python benchmarks/bench_ssim.py --device cuda --sizes 1024x768 --out bench_ssim.json
"""

from __future__ import annotations

import argparse
import time

import torch

from warpsplat.benchmarking import sync, write_results
from warpsplat.constants import SSIM_SIGMA, SSIM_WINDOW
from warpsplat.mapping import ssim as S


def previous_ssim(pred: torch.Tensor, target: torch.Tensor, window: int = SSIM_WINDOW) -> torch.Tensor:
    """The SSIM of warpsplat.mapping.losses at b508ee4 (its blur is :func:`warpsplat.mapping.ssim.blur`):
    two separable blur batches, autograd through everything.  # [H, W, C] x2 -> []"""
    blur = S.blur
    C = pred.shape[2]
    a = pred.permute(2, 0, 1)
    b = target.to(pred.dtype).permute(2, 0, 1).detach()
    g = S.gaussian_window(window, SSIM_SIGMA, pred.dtype, pred.device)
    with torch.no_grad():
        mu_b, bb = blur(torch.cat([b, b * b]), g).split(C)
    mu_a, aa, ab = blur(torch.cat([a, a * a, a * b]), g).split(C)
    c1, c2 = 0.01**2, 0.03**2
    mu_ab, mu_aa, mu_bb = mu_a * mu_b, mu_a * mu_a, mu_b * mu_b
    num = (2.0 * mu_ab + c1) * (2.0 * (ab - mu_ab) + c2)
    den = (mu_aa + mu_bb + c1) * ((aa - mu_aa) + (bb - mu_bb) + c2)
    return (num / den).mean()


IMPLEMENTATIONS = {"previous": previous_ssim, "one-pass": S.ssim}


def one_call(fn, pred, target, backward: bool) -> float:
    """Seconds of one call (synchronised on CUDA)."""
    sync(pred.device)
    t = time.perf_counter()
    value = fn(pred, target)
    if backward:
        torch.autograd.grad(value, pred)
    sync(pred.device)
    return time.perf_counter() - t


def time_interleaved(pred, target, repeats: int, backward: bool) -> dict:
    """Seconds per call of each implementation, fastest of ``repeats`` after a warm-up call; the
    implementations take turns call by call, so that a load on a shared machine meets both alike."""
    times: dict = {name: [] for name in IMPLEMENTATIONS}
    for k in range(repeats + 1):
        for name, fn in IMPLEMENTATIONS.items():
            t = one_call(fn, pred, target, backward)
            if k:
                times[name].append(t)
    return {name: min(ts) for name, ts in times.items()}


def peak_bytes(fn, pred, target) -> int | None:
    if pred.device.type != "cuda":
        return None
    sync(pred.device)
    torch.cuda.reset_peak_memory_stats(pred.device)
    base = torch.cuda.memory_allocated(pred.device)
    torch.autograd.grad(fn(pred, target), pred)
    sync(pred.device)
    return torch.cuda.max_memory_allocated(pred.device) - base


def measure(width: int, height: int, device: str, repeats: int) -> dict:
    gen = torch.Generator().manual_seed(0)
    target = torch.rand(height, width, 3, generator=gen)
    pred = (0.7 * target + 0.3 * torch.rand(height, width, 3, generator=gen)).to(device).requires_grad_(True)
    target = target.to(device)
    row = {"width": width, "height": height}
    values, grads = {}, {}
    for name, fn in IMPLEMENTATIONS.items():
        values[name] = fn(pred, target).detach()
        grads[name] = torch.autograd.grad(fn(pred, target), pred)[0]
        row[f"{name} peak bytes"] = peak_bytes(fn, pred, target)
    for backward, label in ((False, "forward"), (True, "forward+backward")):
        for name, seconds in time_interleaved(pred, target, repeats, backward).items():
            row[f"{name} {label} ms"] = 1e3 * seconds
    row["forward ratio"] = row["previous forward ms"] / row["one-pass forward ms"]
    row["forward+backward ratio"] = row["previous forward+backward ms"] / row["one-pass forward+backward ms"]
    row["value difference"] = abs(float(values["previous"] - values["one-pass"]))
    row["gradient difference / max"] = float((grads["previous"] - grads["one-pass"]).abs().max()
                                             / grads["previous"].abs().max())
    return row


def table(rows: list[dict]) -> str:
    lines = [f"{'size':>10} | {'fwd prev ms':>11} | {'fwd 1-pass ms':>13} | {'ratio':>5} | "
             f"{'f+b prev ms':>11} | {'f+b 1-pass ms':>13} | {'ratio':>5} | {'value diff':>10} | {'grad diff':>9}"]
    for r in rows:
        lines.append(f"{r['width']:>5}x{r['height']:<4} | {r['previous forward ms']:>11.3f} | "
                     f"{r['one-pass forward ms']:>13.3f} | {r['forward ratio']:>5.2f} | "
                     f"{r['previous forward+backward ms']:>11.3f} | {r['one-pass forward+backward ms']:>13.3f} | "
                     f"{r['forward+backward ratio']:>5.2f} | {r['value difference']:>10.1e} | "
                     f"{r['gradient difference / max']:>9.1e}")
        if r["previous peak bytes"] is not None:
            lines.append(f"{'':>10}   peak memory of forward + backward: previous "
                         f"{r['previous peak bytes'] / 2**20:.1f} MiB, one-pass {r['one-pass peak bytes'] / 2**20:.1f} MiB")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    ap.add_argument("--sizes", nargs="+", default=None, help="WxH image sizes (default 1024x768 CUDA; 128x96 "
                                                           "256x192 CPU)")
    ap.add_argument("--repeats", type=int, default=None, help="timed calls per size (default 50 CUDA, 15 CPU)")
    ap.add_argument("--out", default="bench_ssim.json", help="JSON output path")
    args = ap.parse_args(argv)
    cuda = torch.device(args.device).type == "cuda"
    sizes = args.sizes or (["1024x768"] if cuda else ["128x96", "256x192"])
    repeats = args.repeats or (50 if cuda else 15)
    rows = []
    for size in sizes:
        w, h = (int(v) for v in size.lower().split("x"))
        rows.append(measure(w, h, args.device, repeats))
    print(f"SSIM ({SSIM_WINDOW}-tap window) on {args.device}, fastest of {repeats} calls each; "
          "ratio = previous / one-pass (above 1: the one-pass SSIM is faster)")
    print(table(rows))
    write_results(args.out, device=args.device, repeats=repeats, torch_threads=torch.get_num_threads(), rows=rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
