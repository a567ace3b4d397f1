"""Training throughput of the perception models alone: images per second of one forward + backward +
AdamW step on random tensors at a training batch and crop, what the card allows for each model before
data, augmentation and validation take their share. The training campaign reads it to size its runs
(epochs, steps) to the minutes it has, and its log's images/s are read against it.

    python benchmarks/bench_train_throughput.py --seg-model warpsplat/perception/models/manet \\
        --raft-model warpsplat/perception/models/raft-stereo --out throughput.json

Rows: the segmentation model in bf16 autocast (fp32 without), channels_last or not; RAFT-Stereo in its
own fp16 autocast at its training iterations. Timed after warm-up steps (cuDNN autotuning), synchronised.
"""

from __future__ import annotations

import argparse
import time

import torch

from warpsplat.benchmarking import write_results
from warpsplat.cli import format_size, image_size


def _time_steps(step, steps: int, warmup: int, device: torch.device) -> float:
    """Seconds per call of ``step()`` after ``warmup`` untimed calls."""
    for _ in range(warmup):
        step()
    if device.type == "cuda":
        torch.cuda.synchronize(device)
    t = time.perf_counter()
    for _ in range(steps):
        step()
    if device.type == "cuda":
        torch.cuda.synchronize(device)
    return (time.perf_counter() - t) / steps


def seg_throughput(model_dir, batch: int, crop: tuple, device, channels_last: bool, amp: bool,
                   steps: int, warmup: int) -> float:
    """Images/s of the segmentation model of ``model_dir`` (its architecture, fresh weights) training on
    ``batch`` random ``crop`` (W, H) images."""
    from warpsplat.constants import NUM_CLASSES
    from warpsplat.perception.segmentation.model import SegmentationModel, autocast

    card = SegmentationModel.load(model_dir, "cpu").config
    model = SegmentationModel(card["arch"], card["encoder"], NUM_CLASSES, None, card["arch_options"]).to(device)
    memory = torch.channels_last if channels_last else torch.contiguous_format
    model = model.to(memory_format=memory).train()
    opt = torch.optim.AdamW(model.parameters(), lr=1e-4)
    W, H = crop
    x = torch.rand(batch, 3, H, W, device=device).contiguous(memory_format=memory)
    y = torch.randint(0, NUM_CLASSES, (batch, H, W), device=device)

    def step():
        with autocast(device, amp):
            logits = model(x)
        loss = torch.nn.functional.cross_entropy(logits.float(), y)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()

    return batch / _time_steps(step, steps, warmup, device)


def raft_throughput(model_dir, batch: int, crop: tuple, device, steps: int, warmup: int) -> float:
    """Image pairs/s of RAFT-Stereo (the config of ``model_dir``, fresh weights) training on ``batch``
    random ``crop`` (W, H) pairs at its training iterations."""
    from warpsplat.perception.raft_stereo import io
    from warpsplat.perception.raft_stereo.model import RAFTStereo

    cfg = io.load(model_dir, "cpu")[0].cfg
    model = RAFTStereo(cfg).to(device).train()
    opt = torch.optim.AdamW(model.parameters(), lr=1e-4)
    W, H = crop
    left = torch.rand(batch, 3, H, W, device=device) * 255
    right = torch.rand(batch, 3, H, W, device=device) * 255

    def step():
        predictions = model(left, right, amp=True)
        loss = sum(p.float().abs().mean() for p in predictions)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()

    return batch / _time_steps(step, steps, warmup, device)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seg-model", default=None, metavar="MODEL_DIR", help="segmentation model folder (default: none)")
    p.add_argument("--seg-batch", type=int, default=32, help="(default: %(default)s)")
    p.add_argument("--seg-crop", type=image_size, default="512x384", metavar="WxH", help="(default: %(default)s)")
    p.add_argument("--raft-model", default=None, metavar="MODEL_DIR", help="RAFT-Stereo model folder (default: none)")
    p.add_argument("--raft-batch", type=int, default=8, help="(default: %(default)s)")
    p.add_argument("--raft-crop", type=image_size, default="512x256", metavar="WxH", help="(default: %(default)s)")
    p.add_argument("--steps", type=int, default=10, help="timed steps per row (default: %(default)s)")
    p.add_argument("--warmup", type=int, default=3, help="untimed steps first (default: %(default)s)")
    p.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu", help="(default: %(default)s)")
    p.add_argument("--out", default="train_throughput.json", help="(default: %(default)s)")
    args = p.parse_args(argv)
    device = torch.device(args.device)
    torch.backends.cudnn.benchmark = True
    card = torch.cuda.get_device_name(device) if device.type == "cuda" else "cpu"
    rows = []
    print(f"training throughput on {card}\n| model | batch | crop | precision | memory | images/s |\n|---|---|---|---|---|---|")

    def add(model, batch, crop, precision, memory, ips):
        rows.append({"model": model, "batch": batch, "crop": format_size(crop), "precision": precision,
                     "memory_format": memory, "images_per_s": ips})
        print(f"| {model} | {batch} | {format_size(crop)} | {precision} | {memory} | {ips:.1f} |", flush=True)

    if args.seg_model:
        amp_modes = (True, False) if device.type == "cuda" else (False,)
        for amp in amp_modes:
            for channels_last in (False, True):
                ips = seg_throughput(args.seg_model, args.seg_batch, args.seg_crop, device, channels_last, amp,
                                     args.steps, args.warmup)
                add("segmentation", args.seg_batch, args.seg_crop, "bf16" if amp else "fp32",
                    "channels_last" if channels_last else "contiguous", ips)
    if args.raft_model:
        ips = raft_throughput(args.raft_model, args.raft_batch, args.raft_crop, device, args.steps, args.warmup)
        add("raft-stereo", args.raft_batch, args.raft_crop, "fp16" if device.type == "cuda" else "fp32",
            "contiguous", ips)
    write_results(args.out, device=card, rows=rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
