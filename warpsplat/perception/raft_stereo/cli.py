"""``warpsplat train-stereo DATA --out MODEL_DIR``: train RAFT-Stereo on simulator stereo pairs (resumable)."""

from __future__ import annotations

from ...cli import format_size, image_size
from ...constants import STEREO_AUGMENTATIONS
from ...workers import usable_cores
from ..train_settings import TrainSettings
from .config import PRESETS


def add_training_options(p, defaults: TrainSettings) -> None:
    """Options of the resumable training loop, shared by train-stereo and train-mono."""
    p.add_argument("data", nargs="+", help="spirals sets / traverses, or folders of them (make-depth-data)")
    p.add_argument("--out", required=True, help="model folder (weights, card, losses.png, train_state.pt)")
    p.add_argument("--steps", type=int, default=defaults.steps, help="total steps (default: %(default)s)")
    p.add_argument("--batch-size", type=int, default=defaults.batch_size, help="crops per optimiser step (default: %(default)s)")
    p.add_argument("--lr", type=float, default=defaults.lr, help="one-cycle peak (default: %(default)s)")
    h, w = defaults.crop  # TrainSettings.crop is (h, w); the command line writes WxH like every size
    p.add_argument("--crop", type=image_size, default=format_size((w, h)), metavar="WxH",
                   help="random crop size, width x height (default: %(default)s)")
    p.add_argument("--max-minutes", type=float, default=defaults.max_minutes,
                   help="stop after this many minutes with a checkpoint; re-run to continue (default: %(default)s)")
    p.add_argument("--checkpoint-every", type=int, default=defaults.checkpoint_every,
                   help="steps between saved training states (default: %(default)s)")
    p.add_argument("--workers", type=int, default=None,
                   help=f"data loader worker processes (default: {defaults.num_workers}, at most one per CPU core)")
    p.add_argument("--seed", type=int, default=defaults.seed, help="initialisation, crop and augmentation seed (default: %(default)s)")
    p.add_argument("--device", default=None, help="cpu or cuda[:N] (default: cuda if available)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def settings_from_args(args) -> TrainSettings:
    w, h = args.crop  # --crop WxH -> TrainSettings.crop (h, w)
    return TrainSettings(steps=args.steps, batch_size=args.batch_size, lr=args.lr, crop=(h, w),
                         max_minutes=args.max_minutes, checkpoint_every=args.checkpoint_every,
                         seed=args.seed, num_workers=args.workers if args.workers is not None else min(TrainSettings.num_workers, usable_cores()))


def report(summary: dict, out) -> int:
    from ...distributed import is_main

    if not is_main():
        return 0
    state = "finished" if summary["complete"] else "stopped for time (run the same command again to continue)"
    print(f"{state}: {summary['steps_done']} steps, {summary['train_seconds']:.0f} s on {summary['device']} -> {out}")
    if summary.get("validation"):
        print("validation: " + ", ".join(f"{k} {v:.4g}" for k, v in summary["validation"].items()
                                         if isinstance(v, float)))
    return 0


def add_parser(sub) -> None:
    p = sub.add_parser("train-stereo", help="train the RAFT-Stereo depth model (resumable)",
                       description=__doc__.splitlines()[0])
    add_training_options(p, TrainSettings())
    p.add_argument("--preset", choices=sorted(PRESETS), default="small", help="network size (default: %(default)s)")
    p.add_argument("--augment", choices=STEREO_AUGMENTATIONS, default="camera",
                   help="camera: zoom, rectification error, colour, exposure, vignetting, blur, noise (left and "
                        "right apart); photometric: colour, gamma, noise only (default: %(default)s)")
    p.add_argument("--init", default=None, metavar="MODEL_DIR",
                   help="start from this model folder's weights and config (e.g. fp16 weights brought back from a "
                        "GPU; fresh optimiser and schedule; --preset ignored)")
    p.set_defaults(func=run)


def run(args) -> int:
    from ...distributed import session
    from ...folders import no_empty_folder_left
    from ...mapping.cli import default_device
    from .train import train_stereo

    with session(args.device or default_device()) as device, no_empty_folder_left(args.out):
        summary = train_stereo(args.data, args.out, args.preset, settings_from_args(args), device,
                               not args.no_progress, args.augment, args.init)
        return report(summary, args.out)  # inside the session: under torchrun rank 0 alone reports
