"""Ship a retrained model over the shipped one, if it beats it on every unseen set given.

    python benchmarks/ship_model.py /tmp/job/seg --kind segmentation --into warpsplat/perception/models/manet \
        --bench "spirals paper seed 1234, test, 1024x768, CPU fp32=/tmp/bs_paper/bench_seg.json" \
        --device "NVIDIA H100 80GB HBM3 (lent, 2026-12-22)" --minutes 14 --what "..." --data "..." \
        --retrain "MINUTES=21 bash benchmarks/train_campaign.sh" [--history /tmp/job/seg/history.json]

Each ``--bench NAME=PATH`` is a bench-seg / bench-depth JSON holding one row of the shipped folder and
one of the new model (warpsplat.perception.shipping), which ``--bench-row NAME=FOLDER`` names where the
bench ran it from another folder (e.g. ``runs/seg`` on the GPU machine); ``--history`` adds the learning curve (one point a
tenth of the run) to the card. ``--dry-run`` prints the card and writes nothing.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from warpsplat.perception.model_card import KINDS
from warpsplat.perception.shipping import HEADLINE, ship

CURVE_POINTS = 12  # learning-curve points kept in the card


def learning_curve(path: Path) -> dict:
    """A few points of a training history: segmentation's history.json (validation mIoU and rock IoU
    by epoch) or RAFT-Stereo's losses.json ([step, loss] pairs: the mean of the last 100 at each)."""
    doc = json.loads(Path(path).read_text())
    picks = lambda n: sorted({round(i * (n - 1) / (CURVE_POINTS - 1)) for i in range(CURVE_POINTS)})  # noqa: E731
    if isinstance(doc, dict) and "history" in doc:
        h = doc["history"]
        return {"columns": ["epoch", "val_mean_iou", "val_rock_iou", "images_per_s"],
                "points": [[h[i]["epoch"], round(h[i]["val_mean_iou"], 4), round(h[i]["val_iou"]["rock"], 4),
                            round(h[i]["images_per_s"], 1)] for i in picks(len(h))]}
    steps, losses = [int(s) for s, _ in doc], [float(v) for _, v in doc]
    mean = lambda i: sum(losses[max(0, i - 99):i + 1]) / (i + 1 - max(0, i - 99))  # noqa: E731
    return {"columns": ["step", "train_loss_mean100"],
            "points": [[steps[i], round(mean(i), 3)] for i in picks(len(steps))]}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("new", type=Path, help="the retrained model folder")
    p.add_argument("--kind", required=True, choices=KINDS)
    p.add_argument("--into", type=Path, required=True, help="the shipped model folder it replaces")
    p.add_argument("--bench", action="append", default=[], metavar="NAME=PATH", help="an unseen set's bench JSON")
    p.add_argument("--bench-row", action="append", default=[], metavar="NAME=FOLDER",
                   help="the new model's folder as set NAME's bench named it (default: NEW itself)")
    p.add_argument("--device", required=True, help="the card of the GPU (or CPU) that trained it")
    p.add_argument("--minutes", type=float, required=True, help="training minutes")
    p.add_argument("--what", required=True, help="one sentence: what was trained from what")
    p.add_argument("--data", default=None, help="the training data's commands or description")
    p.add_argument("--retrain", action="append", default=[], help="a command of how to retrain (repeatable)")
    p.add_argument("--history", type=Path, default=None, help="history.json / losses.json of the run")
    p.add_argument("--force", action="store_true", help="ship even where it does not beat the shipped model")
    p.add_argument("--dry-run", action="store_true", help="print the card, write nothing")
    args = p.parse_args(argv)
    benches, rows = {}, {}
    for flag, items, into in (("--bench", args.bench, benches), ("--bench-row", args.bench_row, rows)):
        for item in items:
            name, sep, path = item.rpartition("=")
            if not sep or not name:
                p.error(f"{flag} {item!r}: expected NAME=PATH")
            into[name] = Path(path)
    info = {"device": args.device, "minutes": args.minutes, "what": args.what,
            **({"data": args.data} if args.data else {}), "how_to_retrain": args.retrain,
            **({"curve": learning_curve(args.history)} if args.history else {})}
    try:
        card = ship(args.new, args.into, args.kind, benches, info, force=args.force, dry_run=args.dry_run, rows=rows)
    except (ValueError, FileNotFoundError) as exc:
        print(f"ship_model: {exc}", file=sys.stderr)
        return 1
    print(json.dumps(card, indent=1) if args.dry_run else f"shipped {args.new} -> {args.into}")
    key = HEADLINE[args.kind]
    for name, c in card["unseen"].items():
        print(f"  {name}: {key} {c['previous'][key]:.4f} -> {c['this'][key]:.4f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
