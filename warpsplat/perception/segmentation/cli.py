"""``warpsplat train-seg``, ``train-seg-zoo`` and ``bench-seg``: train segmentation models on a spirals
data set with the seed paper's recipe (resumable), and benchmark them (the paper's Table 4)."""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path

from ...cli import format_size, image_size
from ...constants import (CLASS_NAMES, SEG_ACCUMULATION, SEG_BATCH_SIZE, SEG_BENCH_SIZE, SEG_CE_WEIGHT, SEG_DICE_WEIGHT,
                          SEG_EPOCHS, SEG_FOCAL_ALPHA, SEG_FOCAL_GAMMA, SEG_FOCAL_WEIGHT, SEG_LR, SEG_MIN_LR,
                          SEG_WARMUP_EPOCHS, SEG_WEIGHT_DECAY)
from ...constants import SEG_ARCHITECTURES as ARCHITECTURES

BENCH_JSON = "bench_seg.json"
BENCH_MD = "bench_seg.md"


def option_arg(text: str) -> tuple:
    """``KEY=JSON`` -> (key, value)."""
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    try:
        return key, json.loads(value)
    except json.JSONDecodeError:
        return key, value


def class_weights_arg(text: str) -> tuple:
    """``W,W,...`` (one positive number per class) -> a tuple of floats."""
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        values = ()
    if len(values) != len(CLASS_NAMES) or not all(0 < v < float("inf") for v in values):
        raise argparse.ArgumentTypeError(f"expected {len(CLASS_NAMES)} comma-separated numbers > 0 "
                                         f"({', '.join(CLASS_NAMES)}), got {text!r}")
    return values


def scales_arg(text: str) -> tuple:
    """``S,S,...`` (numbers in (0, 1]) -> a tuple of floats."""
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        values = ()
    if not values or not all(0 < v <= 1 for v in values):
        raise argparse.ArgumentTypeError(f"expected comma-separated scales in (0, 1], e.g. 1,0.5, got {text!r}")
    return values


def _add_recipe(p: argparse.ArgumentParser) -> None:
    p.add_argument("dataset", help="a spirals data set folder ('warpsplat simulate --dataset spirals')")
    p.add_argument("--out", required=True, help="output folder (a model directory; re-running resumes)")
    p.add_argument("--encoder-weights", choices=("none", "imagenet"), default="none",
                   help="start the encoder from ImageNet weights (needs them downloadable; default: none)")
    p.add_argument("--encoder-depth", type=int, default=None, help="encoder stages used (default: the arch's, 5)")
    p.add_argument("--decoder-channels", default=None,
                   help="decoder channels, comma separated (e.g. 128,64,32,16,16; default: the arch's)")
    p.add_argument("--arch-option", type=option_arg, action="append", default=[], metavar="KEY=VALUE",
                   help="any other option of the smp architecture, VALUE as JSON (repeatable)")
    p.add_argument("--size", "--resolution", type=image_size, default=None, metavar="WxH",
                   help="train at this size (frames resized once; default: the data set's)")
    p.add_argument("--crop", type=image_size, default=None, metavar="WxH",
                   help="train on random windows of this size, validate on whole frames (default: none)")
    p.add_argument("--scales", type=scales_arg, default=None, metavar="S,S,...",
                   help="draw each micro-batch at one of these image scales in (0, 1], uniformly: a window of "
                        "crop / scale is cut and resized by scale, so one model serves cameras of one field of view "
                        "at several resolutions (1,0.5,0.3125: 1024x768 frames at 512x384 and 320x240 too) "
                        "(default: the frames' own scale)")
    p.add_argument("--epochs", type=int, default=SEG_EPOCHS, help=f"epochs (default: {SEG_EPOCHS})")
    p.add_argument("--batch-size", type=int, default=SEG_BATCH_SIZE, help=f"images per batch (default: {SEG_BATCH_SIZE})")
    p.add_argument("--accumulation", type=int, default=SEG_ACCUMULATION,
                   help=f"batches per optimiser step (default: {SEG_ACCUMULATION})")
    p.add_argument("--lr", type=float, default=SEG_LR, help=f"AdamW peak learning rate (default: {SEG_LR:g})")
    p.add_argument("--min-lr", type=float, default=SEG_MIN_LR, help=f"end of the cosine decay (default: {SEG_MIN_LR:g})")
    p.add_argument("--weight-decay", type=float, default=SEG_WEIGHT_DECAY,
                   help=f"AdamW weight decay (default: {SEG_WEIGHT_DECAY:g})")
    p.add_argument("--warmup-epochs", type=float, default=SEG_WARMUP_EPOCHS,
                   help=f"linear warm-up epochs (default: {SEG_WARMUP_EPOCHS})")
    p.add_argument("--ce-weight", type=float, default=SEG_CE_WEIGHT, help=f"cross-entropy weight (default: {SEG_CE_WEIGHT})")
    p.add_argument("--dice-weight", type=float, default=SEG_DICE_WEIGHT, help=f"Dice weight (default: {SEG_DICE_WEIGHT})")
    p.add_argument("--focal-weight", type=float, default=SEG_FOCAL_WEIGHT, help=f"focal weight (default: {SEG_FOCAL_WEIGHT})")
    p.add_argument("--focal-gamma", type=float, default=SEG_FOCAL_GAMMA, help=f"focal gamma (default: {SEG_FOCAL_GAMMA})")
    p.add_argument("--focal-alpha", type=float, default=SEG_FOCAL_ALPHA, help=f"focal alpha (default: {SEG_FOCAL_ALPHA})")
    p.add_argument("--class-weights", type=class_weights_arg, default=None, metavar="W,W,...",
                   help=f"CE and focal weight of each class ({', '.join(CLASS_NAMES)}), e.g. 1,3,1,1,1,1 "
                        "to count rock pixels three times (default: all 1)")
    p.add_argument("--no-augment", action="store_true", help="no augmentations (default: brightness, gamma, flip, crop)")
    p.add_argument("--no-amp", action="store_true", help="no bf16 autocast on CUDA (default: autocast)")
    p.add_argument("--init", default=None, metavar="MODEL_DIR",
                   help="start from the weights of this model directory (e.g. fp16 weights brought back from "
                        "a GPU; a fresh optimiser and schedule; the architecture options must match)")
    p.add_argument("--seed", type=int, default=0, help="initialisation, order and augmentation seed (default: 0)")
    p.add_argument("--device", default=None, help="torch device (default: cuda if available, else cpu)")
    p.add_argument("--max-minutes", type=float, default=None,
                   help="stop cleanly after about this many minutes of training, saving the state; run the "
                        "same command again to resume (default: no limit)")
    p.add_argument("--overwrite", action="store_true", help="start again, discarding a saved training state")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")


def _config(args, arch: str, encoder):
    from .losses import SegLossConfig
    from .train import TrainConfig

    options = dict(args.arch_option)
    if args.encoder_depth is not None:
        options["encoder_depth"] = args.encoder_depth
    if args.decoder_channels:
        values = [int(v) for v in args.decoder_channels.split(",")]
        options["decoder_channels"] = values if len(values) > 1 else values[0]
    return TrainConfig(arch=arch, encoder=encoder, arch_options=options,
                       encoder_weights=None if args.encoder_weights == "none" else args.encoder_weights,
                       size=args.size, crop=args.crop, scales=args.scales, epochs=args.epochs, batch_size=args.batch_size,
                       accumulation=args.accumulation, lr=args.lr, min_lr=args.min_lr, weight_decay=args.weight_decay,
                       warmup_epochs=args.warmup_epochs,
                       loss=SegLossConfig(args.ce_weight, args.dice_weight, args.focal_weight, args.focal_gamma,
                                          args.focal_alpha, args.class_weights),
                       augment=not args.no_augment, amp=not args.no_amp, seed=args.seed, init=args.init)


def _command(args) -> str:
    argv = getattr(args, "argv", sys.argv[1:])
    return "warpsplat " + " ".join(shlex.quote(str(a)) for a in argv)


def add_parser(sub) -> None:
    p = sub.add_parser("train-seg", help="train a segmentation model on a spirals data set (resumable)",
                       description="Train one zoo architecture with the seed paper's recipe into a model "
                                   "directory (best validation mIoU kept, curves.png, history.json); "
                                   "running the same command again resumes.")
    _add_recipe(p)
    p.add_argument("--arch", choices=tuple(ARCHITECTURES), default="manet", help="architecture (default: manet)")
    p.add_argument("--encoder", default=None, help="smp or tu-<timm> encoder (default: the architecture's)")
    p.add_argument("--no-test", action="store_true", help="do not score the test split when training completes")
    p.set_defaults(func=run_train)

    z = sub.add_parser("train-seg-zoo", help="train several architectures with one recipe and equal epochs",
                       description="Train each architecture into OUT/<arch>/ with the same recipe; resumable "
                                   "per architecture (finished ones are skipped).")
    _add_recipe(z)
    z.add_argument("--archs", nargs="+", choices=tuple(ARCHITECTURES), default=list(ARCHITECTURES),
                   help="architectures, in order (default: all twelve)")
    z.add_argument("--encoder", action="append", type=option_arg, default=[], metavar="ARCH=ENCODER",
                   help="encoder of one architecture (repeatable; default: each architecture's)")
    z.set_defaults(func=run_zoo)

    b = sub.add_parser("bench-seg", help="benchmark segmentation models on a spirals test split or a traverse (Table 4)",
                       description="Size, parameters, FPS at 1024x768, per-class IoU, mIoU and pixel accuracy "
                                   "on the test split, as Markdown and JSON.")
    b.add_argument("dataset", help="a spirals data set folder (its test split), or a traverse (all its frames: "
                                   "what a rover sees)")
    b.add_argument("--archs", nargs="*", choices=tuple(ARCHITECTURES), default=[],
                   help="architectures: MODELS_ROOT/<arch> if trained, else untrained (size and FPS only)")
    b.add_argument("--models-root", default=None, help="folder of trained models, one per architecture")
    b.add_argument("--models", nargs="*", default=[], help="further model directories")
    b.add_argument("--out", default=".", help=f"folder for {BENCH_MD} and {BENCH_JSON} (default: .)")
    b.add_argument("--fps-size", type=image_size, default=format_size(SEG_BENCH_SIZE), metavar="WxH",
                   help="image size of the FPS timing (default: %(default)s)")
    b.add_argument("--fps-runs", type=int, default=50, help="timed runs per model (default: 50)")
    b.add_argument("--device", default=None, help="torch device (default: cuda if available, else cpu)")
    b.add_argument("--no-progress", action="store_true", help="no progress bars")
    b.set_defaults(func=run_bench)


def _report(r: dict) -> None:
    best = r["best"]
    state = "complete" if r["complete"] else "stopped (time budget): run the same command again to resume"
    miou = best.get("val_mean_iou")
    print(f"{r['out']}: epoch {r['epoch']}/{r['epochs']}, {state}; best validation mIoU "
          f"{100 * miou:.1f}% (epoch {best.get('epoch')})" if miou is not None and miou >= 0 else f"{r['out']}: {state}")


def run_train(args) -> int:
    from ..._warp import default_device
    from ...distributed import is_main, session
    from .train import finish_training, train_segmentation

    cfg = _config(args, args.arch, args.encoder)
    with session(args.device or default_device()) as device:  # under torchrun: data-parallel
        r = train_segmentation(args.dataset, args.out, cfg, device, args.max_minutes, not args.no_progress,
                               args.overwrite, _command(args))
        main = is_main()
    if not main:  # rank 0 scores the test split and reports
        return 0
    if r["complete"] and not args.no_test:
        test = finish_training(args.dataset, args.out, device, not args.no_progress)
        if test:
            print(f"test split: mIoU {100 * test['mean_iou']:.1f}%, pixel accuracy {100 * test['pixel_accuracy']:.2f}%")
    _report(r)
    return 0


def run_zoo(args) -> int:
    from ..._warp import default_device
    from ...distributed import is_main, session
    from .zoo_run import train_zoo

    template = _config(args, args.archs[0], None)
    with session(args.device or default_device()) as device:  # under torchrun: data-parallel
        results = train_zoo(args.dataset, args.out, args.archs, template, device, args.max_minutes,
                            not args.no_progress, _command(args), dict(args.encoder))
        main = is_main()
    if not main:
        return 0
    for arch, r in results.items():
        print(f"{arch}: {'complete' if r['complete'] else 'not complete'}"
              + (" (already)" if r.get("skipped") else f", epoch {r.get('epoch', 0)}/{args.epochs}"))
    if not all(r["complete"] for r in results.values()):
        print("time budget used up: run the same command again to go on")
    return 0


def run_bench(args) -> int:
    import torch

    from ..._warp import default_device
    from ...benchmarking import write_results
    from .bench import bench_row, markdown_table, model_candidates, rock_distribution_table, rock_recall_table
    from .data import is_traverse, load_split
    from .model import SegmentationModel
    from .rock_recall import rock_distribution
    from .rocks import split_rocks

    device = torch.device(args.device or default_device())
    candidates = model_candidates(args.archs, args.models_root, args.models)
    if not candidates:
        raise ValueError("archs / models: name at least one architecture or model directory")
    test = rocks = None
    if any(d is not None for _, d in candidates):
        test = load_split(args.dataset, "test", None, not args.no_progress, depth=True)
        rocks = split_rocks(test.labels.numpy(), test.depth.numpy(), test.focal.numpy())
        test.depth = None  # the rocks keep what the scores need
    rows = []
    for name, d in candidates:
        model = SegmentationModel.load(d, device) if d is not None else SegmentationModel(name)
        rows.append(bench_row(name, model, test, device, args.fps_runs, d, args.fps_size, rocks))
        print(f"[bench-seg] {name}: {rows[-1]['fps']:.1f} FPS" + (f", mIoU {100 * rows[-1]['mean_iou']:.1f}%"
                                                               if rows[-1].get("mean_iou") is not None else ""),
              flush=True)
    device_name = torch.cuda.get_device_name(device) if device.type == "cuda" else "CPU"
    table = markdown_table(rows, device_name)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    scored = "Every frame of the traverse" if is_traverse(args.dataset) else "Test split of"
    text = f"{scored} `{args.dataset}`; FPS at {format_size(args.fps_size)} on {device_name}.\n\n{table}\n"
    extra = {}
    if rocks is not None:
        extra["rock_sizes"] = dist = rock_distribution(rocks)
        text += (f"\n## Rock recall by size and range (%)\n\nRule: {dist['rule']}.\n\n{rock_recall_table(rows)}\n"
                 f"\n## The test split's rocks\n\n{rock_distribution_table(dist)}\n")
    (out / BENCH_MD).write_text(text)
    write_results(out / BENCH_JSON, dataset=str(args.dataset), device=device_name, **extra, rows=rows)
    print(table)
    return 0
