"""Training data for the learned depth models: several spirals sets (and optionally traverses), each
from its own seed with a random stereo baseline and sun, in one folder (``DIR/spirals_NN``, ``DIR/traverse_NN``).
Sets already written are kept, so an interrupted run continues."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

from ..cli import image_size
from ..constants import DEPTH_DATA_BASELINE_RANGE as BASELINE_RANGE
from ..constants import DEPTH_DATA_SUN_ELEVATION as SUN_ELEVATION_RANGE
from ..folders import foreign_entries


def _randomised(cfg, rng, size):
    """``cfg`` with a random baseline, a random sun (spirals scenes draw their own again) and ``size``."""
    cam = dataclasses.replace(cfg.camera, baseline=float(rng.uniform(*BASELINE_RANGE)))
    if size is not None:
        cam = dataclasses.replace(cam, width=int(size[0]), height=int(size[1]))
    render = dataclasses.replace(cfg.render, sun_azimuth_deg=float(rng.uniform(0.0, 360.0)),
                                 sun_elevation_deg=float(rng.uniform(*SUN_ELEVATION_RANGE)))
    return dataclasses.replace(cfg, camera=cam, render=render)


SET_FOLDER = re.compile(r"(spirals|traverse)_\d{2,}")  # the sets make-depth-data writes (OUT/spirals_00, ...)


def make_depth_data(out, preset: str = "demo", spirals: int = 2, traverses: int = 0, seed: int = 100,
                    size: tuple | None = None, device: str | None = None, progress: bool = True) -> list[Path]:
    """Write ``spirals`` spirals sets and ``traverses`` traverses of ``preset`` (image ``size = (w, h)``
    if given) with seeds ``seed, seed + 1, ...`` and random baselines; returns their folders."""
    import numpy as np

    from ..dataset import META_FILE
    from ..sim.presets import preset as traverse_preset
    from ..sim.presets import spirals_preset
    from ..sim.simulate import simulate
    from ..sim.spirals import simulate_spirals

    if spirals < 0 or traverses < 0 or spirals + traverses == 0:
        raise ValueError(f"spirals and traverses must be >= 0 and not both 0, got {spirals} and {traverses}")
    out = Path(out)
    if (out / META_FILE).exists():
        raise ValueError(f"--out: {out} is a data set itself; make-depth-data writes its sets into a folder "
                         "of their own (OUT/spirals_NN, OUT/traverse_NN)")
    others = foreign_entries(out, SET_FOLDER.fullmatch)
    if others:
        raise ValueError(f"--out: {out} holds files of something else ({others}); make-depth-data writes into a new "
                         "or empty folder, or one of its own to go on with")
    out.mkdir(parents=True, exist_ok=True)
    folders = []
    jobs = [("spirals", k, spirals_preset, simulate_spirals) for k in range(spirals)]
    jobs += [("traverse", k, traverse_preset, simulate) for k in range(traverses)]
    for n, (kind, k, make_cfg, job) in enumerate(jobs):
        folder = out / f"{kind}_{k:02d}"
        folders.append(folder)
        if (folder / META_FILE).is_file():
            continue  # finished earlier (meta.json is written last)
        s = seed + n
        cfg = _randomised(make_cfg(preset), np.random.default_rng([s, 7]), size)
        job(cfg, folder, seed=s, progress=progress, device=device, overwrite=folder.exists())
    return folders


def add_parser(sub) -> None:
    p = sub.add_parser("make-depth-data", help="simulate training data for the learned depth models",
                       description=__doc__)
    p.add_argument("--out", required=True, help="folder for the data sets")
    p.add_argument("--preset", choices=("tiny", "demo", "paper"), default="demo", help="sim preset (default: %(default)s)")
    p.add_argument("--spirals", type=int, default=2, help="spirals sets (default: %(default)s)")
    p.add_argument("--traverses", type=int, default=0, help="traverses (default: %(default)s)")
    p.add_argument("--seed", type=int, default=100, help="seed of the first set; the others count up (default: %(default)s)")
    p.add_argument("--size", type=image_size, default=None, metavar="WxH",
                   help="image size (default: the preset's)")
    p.add_argument("--device", default=None, help="Warp device (default: cuda:0 if available)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..folders import no_empty_folder_left

    with no_empty_folder_left(args.out):
        folders = make_depth_data(args.out, args.preset, args.spirals, args.traverses, args.seed, args.size,
                                  args.device, not args.no_progress)
    print(f"{len(folders)} data sets in {args.out}")
    return 0
