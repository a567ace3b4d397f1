"""``warpsplat train-mono DATA --out MODEL_DIR``: train the small Depth-Anything-V2-style monocular model (resumable)."""

from __future__ import annotations

from ..raft_stereo.cli import add_training_options, report, settings_from_args
from ..train_settings import TrainSettings

DEFAULTS = TrainSettings(lr=2e-4, crop=(252, 336))


def add_parser(sub) -> None:
    p = sub.add_parser("train-mono", help="train the small monocular depth model from scratch (resumable)",
                       description=__doc__.splitlines()[0])
    add_training_options(p, DEFAULTS)
    p.add_argument("--size", choices=("small", "tiny"), default="small", help="model size (default: %(default)s)")
    p.set_defaults(func=run)


def run(args) -> int:
    from ...distributed import session
    from ...folders import no_empty_folder_left
    from ...mapping.cli import default_device
    from .small_model import train_mono

    with session(args.device or default_device()) as device, no_empty_folder_left(args.out):
        summary = train_mono(args.data, args.out, args.size, settings_from_args(args), device, not args.no_progress)
        return report(summary, args.out)  # inside the session: under torchrun rank 0 alone reports
