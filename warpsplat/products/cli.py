"""``warpsplat export RUN --dem OUT``: the map products a rover planner consumes, rasterised from the
map (--surface: its means per cell, filled by its density): elevation, majority class, slope,
roughness, height above ground and hazards, as float32 / uint8 .npy with a JSON sidecar (georeference
and the surface rule), GeoTIFF and colour PNGs. OUT must be new or empty unless
--overwrite (files of the same names are replaced); the files are written beside it first and moved in
when all are done."""

from __future__ import annotations

from ..constants import (DEM_CELL_SIZE, DEM_MIN_COVERAGE, DEM_SURFACE, DEM_SURFACES, GROUND_WINDOW, KEEP_OUT_RADIUS,
                         ROCK_HAZARD_HEIGHT, SLOPE_HAZARD_DEG)


def add_parser(sub) -> None:
    p = sub.add_parser("export", help="export map products (DEM, slope, hazards) from a run or a 3DGS PLY",
                       description=" ".join(__doc__.split()))
    p.add_argument("run", help="a run folder written by 'warpsplat map' (its map.ply) or any 3DGS PLY file")
    p.add_argument("--dem", required=True, metavar="OUT", help="folder for the rasters, dem.json and the PNGs")
    p.add_argument("--cell-size", type=float, default=DEM_CELL_SIZE, help="cell side, m (default %(default)s)")
    p.add_argument("--extent", type=float, nargs=4, default=None, metavar=("XMIN", "YMIN", "XMAX", "YMAX"),
                   help="area, m (default: the Gaussians' xy box plus a margin)")
    p.add_argument("--surface", choices=DEM_SURFACES, default=DEM_SURFACE,
                   help="what the elevation is read from: the Gaussians' means per cell, filled by the density "
                        "where a cell holds none (the best LAC measured); the means alone; the density alone "
                        "(default %(default)s)")
    p.add_argument("--min-coverage", type=float, default=DEM_MIN_COVERAGE,
                   help="composited opacity a density cell needs to be known (default %(default)s)")
    p.add_argument("--rock-height", type=float, default=ROCK_HAZARD_HEIGHT,
                   help="obstacle height above the local ground that is a hazard, m (default %(default)s)")
    p.add_argument("--slope-limit", type=float, default=SLOPE_HAZARD_DEG, help="steepest safe slope, degrees "
                   "(default %(default)s)")
    p.add_argument("--keep-out", type=float, default=KEEP_OUT_RADIUS,
                   help="keep-out radius around the lander, rovers and astronauts, m (default %(default)s)")
    p.add_argument("--ground-window", type=float, default=GROUND_WINDOW,
                   help="diameter of the local-ground filter, m (default %(default)s)")
    p.add_argument("--device", default="cpu", help="cpu or cuda[:N] (default %(default)s)")
    p.add_argument("--overwrite", action="store_true", help="write into an OUT folder that is not empty")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


EXPORT_STAGES = ("read the map", "rasterise", "write the files")


def run(args) -> int:
    from tqdm import tqdm

    from ..folders import check_output, written_in_place
    from ..mapfile import EMPTY_MAP, load_map_and_variance, resolve_map
    from .products import map_products
    from .terrain import HazardConfig
    from .writers import write_products

    if not 0 < args.min_coverage <= 1:
        raise ValueError(f"--min-coverage must lie in (0, 1], got {args.min_coverage}")
    config = HazardConfig(rock_height=args.rock_height, slope_limit=args.slope_limit,
                          keep_out_radius=args.keep_out, ground_window=args.ground_window)
    check_output(args.dem, args.overwrite, "--overwrite replaces the files of an earlier export in it", name="--dem")
    source = resolve_map(args.run)  # before any work: a missing map is one line
    with tqdm(total=len(EXPORT_STAGES), desc="export", unit="stage", disable=args.no_progress) as stages:
        stages.set_postfix_str(EXPORT_STAGES[0])
        gmap, variance = load_map_and_variance(source, args.device)
        if len(gmap) == 0:
            raise ValueError(f"{source}: {EMPTY_MAP}: nothing to export")
        stages.update(1)
        stages.set_postfix_str(EXPORT_STAGES[1])
        products = map_products(gmap, args.cell_size, args.extent, config, args.min_coverage, surface=args.surface,
                                variance=variance)
        stages.update(1)
        stages.set_postfix_str(EXPORT_STAGES[2])
        with written_in_place(args.dem) as staging:
            names = list(write_products(staging, products, source=str(source)))
        stages.update(1)
    known = products.elevation == products.elevation
    g = products.grid
    print(f"{len(gmap):,} Gaussians -> {g.nx} x {g.ny} cells of {g.cell_size * 100:g} cm, {known.mean() * 100:.0f} % "
          f"known, {(products.traversable[known]).mean() * 100 if known.any() else 0:.0f} % of those traversable; "
          f"{len(names)} files in {args.dem}")
    return 0
