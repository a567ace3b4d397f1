"""The documentation's first pictures, from what the project measured (nothing here maps or scores):

    python benchmarks/docs_figures.py range --report docs/paper_slice.md     # docs/images/paper_slice_range_precision.png
    python benchmarks/docs_figures.py run --run runs/demo/runs/depth-sgbm_seg-manet
        # docs/images/demo_heldout_view.png and demo_top_down.png

    python benchmarks/docs_figures.py segmentation --data runs/slice/dataset --frames 2 10 18
        # docs/images/paper_slice_segmentation.png: the shipped MANet on the slice's frames

``range`` draws the report's own table "By range of the nearest mapped view" of its SGBM-depth,
MANet-label cell (precision and recall of 3DGS against the point cloud by range), as the demo draws a
slice's breakdown; ``run`` renders a scored run's map at one held-out frame beside that frame's
ground truth (RGB, depth, classes), and its top-down figure as the demo draws it; ``segmentation`` puts a
segmentation model's classes beside the true ones on frames of a data set, with each frame's IoU of
the classes in it in the caption.
"""

from __future__ import annotations

import argparse
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
IMAGES = ROOT / "docs" / "images"
SECTION = "### estimated (sgbm) depth, estimated (manet) segmentation"
TABLE = "By range of the nearest mapped view:"
# report column -> breakdown key, per method (the report's names: warpsplat.eval.breakdown.breakdown_table)
COLUMNS = {"points [%]": "rec_share", "Prec. [%]": "precision", "GT [%]": "gt_share", "Recall [%]": "recall"}
METHODS = {"3DGS": "3dgs", "Point cloud": "point_cloud"}


def report_range_rows(report: str, section: str = SECTION) -> dict[str, list[dict]]:
    """``{method: [{"bin", "precision", "rec_share", "recall", "gt_share"}]}`` (fractions) read from a
    demo report's range table of one cell."""
    table = report.split(section, 1)[1].split(TABLE, 1)[1].strip().split("\n\n", 1)[0]
    lines = [ln for ln in table.splitlines() if ln.startswith("|")]
    head = [c.strip() for c in lines[0].strip("|").split("|")]
    rows: dict[str, list[dict]] = {m: [] for m in METHODS.values()}
    for line in lines[2:]:
        cells = dict(zip(head, (c.strip() for c in line.strip("|").split("|"))))
        for shown, method in METHODS.items():
            row = {"bin": cells["Bin"]}
            for column, key in COLUMNS.items():
                value = cells[f"{shown} {column}"]
                row[key] = None if value in ("", "—") else float(value) / 100
            rows[method].append(row)
    return rows


def range_figure(report_path: Path, out: Path) -> Path:
    from warpsplat.eval.breakdown import UNSEEN
    from warpsplat.eval.breakdown_figure import range_precision_figure

    rows = report_range_rows(report_path.read_text())
    rows = {m: [r for r in rs if r["bin"] != UNSEEN] for m, rs in rows.items()}
    return range_precision_figure(out, rows, "The paper slice (CPU), SGBM depth, MANet labels: "
                                             "3DGS against the point cloud by range")


def run_pictures(run_dir: Path, out_dir: Path, pick: int) -> list[Path]:
    import shutil
    import tempfile

    import torch

    from warpsplat.dataset import TraverseDataset
    from warpsplat.eval.evaluate import load_run, run_frames
    from warpsplat.eval.figures import run_figures
    from warpsplat.eval.titles import run_title
    from warpsplat.mapping.outputs import view_row
    from warpsplat.viz import contact_sheet

    torch.set_num_threads(1)
    run = load_run(run_dir)
    ds = TraverseDataset(run.settings["dataset"])
    held = run_frames(run, ds)["held_out"]
    i = held[min(pick, len(held) - 1)]
    f = ds[i]
    rendered = run.mapper.render(run.mapper.camera_for(f.c2w, f.K, f.width, f.height))
    rows = [(f"frame {i}, ground truth", f.rgb.numpy(), f.depth.numpy(), f.labels.numpy()),
            view_row(f"frame {i}, 3DGS map", rendered)]
    title = (f"A held-out frame (never mapped) of the demo traverse, {run_title(run.settings)}: "
             "ground truth and the map's render")
    written = [contact_sheet(out_dir / "demo_heldout_view.png", rows, title, run.mapper.config.max_depth)]
    with tempfile.TemporaryDirectory() as tmp:
        written.append(Path(shutil.copy(run_figures(run, ds, tmp)["top_down"], out_dir / "demo_top_down.png")))
    return written


def class_ious(truth, predicted) -> dict:
    """``{class name: IoU}`` of the classes ``truth`` holds, sky aside (class id arrays of one frame;
    ``warpsplat.eval.segmentation_metrics``'s definition)."""
    import numpy as np

    from warpsplat.constants import CLASS_NAMES, SKY
    from warpsplat.eval.segmentation_metrics import confusion_matrix, scores_from_confusion

    iou = scores_from_confusion(confusion_matrix(np.asarray(predicted), np.asarray(truth))).per_class()
    return {CLASS_NAMES[c]: iou[CLASS_NAMES[c]] for c in sorted(set(np.unique(truth).tolist()) - {SKY})}


def segmentation_pictures(data: Path, model: str, frames: list[int], out: Path, title: str = "") -> Path:
    """Frames of a traverse (or a spirals scene) with their true classes and ``model``'s (a semantic source
    name or ``model:DIR``), each with the frame's IoU of the classes it holds (``title``: the sheet's)."""
    from warpsplat.dataset import TraverseDataset
    from warpsplat.perception.semantics import make_semantic_source
    from warpsplat.viz import segmentation_sheet

    ds, source = TraverseDataset(data), make_semantic_source(model)
    rows = []
    for i in frames:
        f = ds[i]
        truth, predicted = f.labels.numpy(), source(f).labels.cpu().numpy()
        ious = ", ".join(f"{name} {100 * iou:.0f}" for name, iou in class_ious(truth, predicted).items())
        rows.append((f"frame {i}", f.rgb.numpy(), truth, predicted, f"IoU %: {ious}"))
    return segmentation_sheet(out, rows, title or f"{model} on frames of {data}")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="what", required=True)
    r = sub.add_parser("range", help="precision and recall by range, from a report's table")
    r.add_argument("--report", type=Path, default=ROOT / "docs" / "paper_slice.md")
    r.add_argument("--out", type=Path, default=IMAGES / "paper_slice_range_precision.png")
    v = sub.add_parser("run", help="a held-out frame beside the map's render of it, and the map from above")
    v.add_argument("--run", type=Path, required=True, help="a scored run folder")
    v.add_argument("--held-out", type=int, default=1, help="which held-out frame (0: the first)")
    v.add_argument("--out-dir", type=Path, default=IMAGES)
    g = sub.add_parser("segmentation", help="a segmentation model's classes beside the true ones on a data set's frames")
    g.add_argument("--data", type=Path, required=True, help="a traverse folder")
    g.add_argument("--model", default="manet", help="semantic source (default %(default)s: the shipped MANet)")
    g.add_argument("--frames", type=int, nargs="+", default=[0], help="frame indices (default: 0)")
    g.add_argument("--out", type=Path, default=IMAGES / "paper_slice_segmentation.png")
    g.add_argument("--title", default="", help="the sheet's title (default: the model and the data set)")
    args = p.parse_args(argv)
    if args.what == "range":
        paths = [range_figure(args.report, args.out)]
    elif args.what == "segmentation":
        paths = [segmentation_pictures(args.data, args.model, args.frames, args.out, args.title)]
    else:
        paths = run_pictures(args.run, args.out_dir, args.held_out)
    print("wrote " + ", ".join(map(str, paths)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
