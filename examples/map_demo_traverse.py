"""Map the built-in `demo` lunar traverse frame by frame with the library API, then render a novel view.

    python examples/map_demo_traverse.py [--data runs/demo_data] [--out runs/example] [--depth gt|sgbm]

Simulates the traverse if the folder is empty, feeds every frame to the 3DGS mapper and the
point-cloud baseline (the optimiser runs in a background thread while frames arrive), finishes with
the final optimisation pass, exports the map as a 3DGS PLY and writes a novel-view picture (RGB, depth,
semantics). `warpsplat demo` does the same and also evaluates; this script shows the calls.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import torch
from tqdm import tqdm

from warpsplat.dataset import META_FILE, TraverseDataset
from warpsplat.mapping import BackgroundOptimizer, Mapper, MapperConfig, PointCloudMapper
from warpsplat.mapping.outputs import NOVEL_VIEWS_TEXT, novel_cameras, view_row
from warpsplat.perception import make_depth_estimator
from warpsplat.sim.simulate import simulate
from warpsplat.viz import contact_sheet


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=Path("runs/demo_data"), help="traverse folder (simulated if empty)")
    ap.add_argument("--out", type=Path, default=Path("runs/example"))
    ap.add_argument("--depth", choices=("gt", "sgbm"), default="gt")
    ap.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    args = ap.parse_args(argv)
    if args.device == "cpu":
        torch.set_num_threads(1)  # Warp's CPU kernels run on one thread; more torch threads only spin

    if not (args.data / META_FILE).is_file():
        simulate("demo", args.data, seed=0)
    data = TraverseDataset(args.data)
    # coarser than the defaults so that a 2-core CPU maps the traverse in a few minutes
    config = dataclasses.replace(MapperConfig(), voxel_size=0.1, pixel_stride=2, mode="background",
                                 final_iterations=30)
    mapper = Mapper(config, device=args.device, prior_height=data.prior_dem().sample)
    baseline = PointCloudMapper(config, device=args.device)
    depth_of = make_depth_estimator(args.depth)

    t0 = time.perf_counter()
    with BackgroundOptimizer(mapper):  # refines the map while frames keep arriving
        for frame in tqdm(data, desc="mapping", unit="frame"):
            depth = depth_of(frame)
            mapper.add_frame(frame, depth=depth)
            baseline.add_frame(frame, depth=depth)
    mapper.finish()
    print(f"{len(data)} frames in {time.perf_counter() - t0:.1f} s: {len(mapper.map)} Gaussians after "
          f"{mapper.iteration} optimiser steps, {len(baseline.cloud)} baseline points")

    args.out.mkdir(parents=True, exist_ok=True)
    mapper.map.export_ply(args.out / "map.ply")
    baseline.cloud.export_points_ply(args.out / "baseline_points.ply")
    cams = novel_cameras(data.c2w[len(data) // 2], data.K, data.width, data.height)
    rows = [view_row(name, mapper.render(cam)) for name, cam in cams.items()]
    sheet = contact_sheet(args.out / "novel_views.png", rows,
                          f"demo traverse: novel views of the 3DGS map\n({NOVEL_VIEWS_TEXT})")
    print(f"map -> {args.out / 'map.ply'}, pictures -> {sheet}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
