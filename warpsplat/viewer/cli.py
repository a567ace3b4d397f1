"""``warpsplat view RUN``: the run's map in the browser (viser): Gaussian splats coloured by RGB, class,
height or depth, class toggles, the map as it grew (time slider), camera path and keyframes, the point-cloud
baseline and ground truth, a warpsplat render of the view and a "save view as PNG" button. RUN is a run
folder or any standard 3DGS PLY. With --live it follows RUN/live.npz, written by
'warpsplat map --live-every N' while the mapper runs."""

from __future__ import annotations

import time
from pathlib import Path

from ..cli import port_number
from ..constants import VIEWER_POLL_SECONDS


def add_parser(sub) -> None:
    p = sub.add_parser("view", help="show a run's map (or any 3DGS PLY) in the browser",
                       description=" ".join(__doc__.split()))
    p.add_argument("run", help="a run folder written by 'warpsplat map' or a 3DGS .ply file")
    p.add_argument("--port", type=port_number, default=8080, help="HTTP port (0: any free one; default %(default)s)")
    p.add_argument("--host", default="127.0.0.1", help="address to listen on; 0.0.0.0 for other machines "
                   "(default %(default)s)")
    p.add_argument("--live", action="store_true", help="follow RUN/live.npz of a running 'warpsplat map'")
    p.add_argument("--no-layers", action="store_true", help="the map only (no baseline, ground truth, frusta)")
    p.add_argument("--device", default="cpu", help="device of the warpsplat render panel (default %(default)s)")
    p.add_argument("--screenshot", default=None, metavar="PNG",
                   help="open the page in headless Chromium, save a screenshot once the splats are drawn, exit")
    p.add_argument("--seconds", type=float, default=None, help="stop after this long (default: until Ctrl-C)")
    p.set_defaults(func=run)


def run(args) -> int:
    from .._warp import check_device
    from .live import LIVE_FILE, SnapshotFollower
    from .scene import load_run_scene

    args.device = check_device(args.device, "--device")  # before any server starts
    path = Path(args.run)
    if args.live:
        if not path.is_dir():
            raise FileNotFoundError(f"{path}: --live needs the run folder of a running 'warpsplat map'")
        follower = SnapshotFollower(path / LIVE_FILE)
        print(f"waiting for {follower.path}", flush=True)
        scene = follower.wait_for_scene(timeout=args.seconds)
    else:
        follower = None
        print(f"loading {path}" + ("" if args.no_layers or not path.is_dir() else " (the map and its layers)"),
              flush=True)
        scene = load_run_scene(path, with_layers=not args.no_layers)  # raises before any server starts
    viewer = _start(scene, args, path)
    try:
        if args.screenshot:
            return _screenshot(viewer, args)
        print(f"warpsplat viewer: http://{args.host}:{viewer.server.get_port()}  ({len(scene.splats):,} Gaussians; "
              "Ctrl-C stops)", flush=True)
        start = time.time()
        while args.seconds is None or time.time() - start < args.seconds:
            time.sleep(VIEWER_POLL_SECONDS)
            if follower is not None:
                follower.update(viewer)
    finally:
        viewer.stop()
    return 0


def _start(scene, args, path: Path):
    from .app import MapViewer
    from .render import map_renderer

    return MapViewer(scene, host=args.host, port=args.port, out_dir=path if path.is_dir() else path.parent,
                     render_map=map_renderer(args.device))


def _screenshot(viewer, args) -> int:
    from PIL import Image

    from .browser import Chromium
    from .drawn import drawn_predicate

    timeout = args.seconds or 180.0
    print(f"opening the page in headless Chromium; waiting until its {len(viewer.scene.splats):,} Gaussians are "
          f"drawn (at most {timeout:g} s)", flush=True)
    with Chromium() as browser:
        img, ok = browser.screenshot(f"http://127.0.0.1:{viewer.server.get_port()}", drawn_predicate(viewer.scene.splats),
                                     timeout=timeout)
    Path(args.screenshot).parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(img).save(args.screenshot)
    print(f"{'saved' if ok else 'splats not seen in time; saved anyway'}: {args.screenshot}")
    return 0 if ok else 1
