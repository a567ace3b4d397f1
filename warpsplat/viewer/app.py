"""The browser viewer (viser): the map as Gaussian splats with RGB / class / height / depth colouring, a class
legend with one visibility toggle per class, a time slider over the insertion frames (the partial map
as it grew), the camera path and keyframe frusta, the point-cloud baseline and ground truth as optional
layers, a warpsplat render (RGB, depth, classes) of the browser's view, and a button that saves that
view as PNG. ``MapViewer.set_splats`` replaces the map (the live mode calls it as the map grows).
"""

from __future__ import annotations

import math
import threading
import time
from pathlib import Path
from typing import Optional

import numpy as np
import torch

from ..camera import look_at
from ..constants import CLASS_COLORS, CLASS_NAMES
from ..viz import map_classes
from .scene import COLOR_MODES, RunScene, Splats

FRUSTUM_SCALE = 0.3  # m, depth of a keyframe frustum
POINT_SIZE = 0.02  # m, point layers
PATH_COLOR = (255, 60, 60)
RENDER_WIDTH = 320  # px, the warpsplat render panel


def _quat_wxyz(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of a rotation matrix.  # [3, 3] -> [4]"""
    from scipy.spatial.transform import Rotation

    x, y, z, w = Rotation.from_matrix(R).as_quat()
    return np.array([w, x, y, z])


class MapViewer:
    """A viser server showing one :class:`RunScene`. ``host``/``port`` as viser's; ``out_dir`` is where
    "save view" writes PNGs."""

    def __init__(self, scene: RunScene, host: str = "127.0.0.1", port: int = 8080, out_dir=None,
                 render_map=None, verbose: bool = False):
        import viser

        self.server = viser.ViserServer(host=host, port=port, label="warpsplat", verbose=verbose)
        self.server.scene.set_up_direction("+z")
        self.scene = scene
        self.out_dir = Path(out_dir) if out_dir else Path(".")
        self.render_map = render_map  # callable(splats, c2w [4,4], K [3,3], w, h) -> (rgb, depth, labels) or None
        self._lock = threading.RLock()
        self._quiet = False  # GUI callbacks do nothing while set_splats moves the slider
        self._splats: Optional[Splats] = None
        self._splat_handle = None
        self.saved: list[Path] = []
        self.updates = 0  # how many times the splats were sent
        self._add_static_layers()
        self._build_gui()
        self.set_splats(scene.splats)
        self._frame_initial_camera(scene.splats)

    # -- GUI ----------------------------------------------------------------------------------------

    def _build_gui(self) -> None:
        gui = self.server.gui
        gui.add_markdown(f"**warpsplat** — `{Path(self.scene.source).name}`")
        self.info = gui.add_markdown("")
        self.color_mode = gui.add_dropdown("colour", COLOR_MODES, initial_value="rgb",
                                           hint="depth: distance from your camera when chosen")
        self.color_mode.on_update(lambda _: self.refresh())
        self.time = gui.add_slider("frame ≤", -1, 1, 1, 1, hint="show the Gaussians inserted up to this frame")
        self.time.on_update(lambda _: self.refresh())
        with gui.add_folder("classes"):
            self.class_toggles = {}  # class id -> its checkbox; sky only if the map holds sky-labelled Gaussians
            shown = map_classes(self.scene.splats.labels)
            for c in shown:
                box = gui.add_checkbox(CLASS_NAMES[c], True, hint=f"colour rgb{tuple(CLASS_COLORS[c])}")
                box.on_update(lambda _: self.refresh())
                self.class_toggles[c] = box
            gui.add_html("".join(f'<span style="display:inline-block;margin:2px 6px 2px 0"><span style="display:'
                                 f'inline-block;width:12px;height:12px;background:rgb{tuple(CLASS_COLORS[c])};'
                                 f'margin-right:4px"></span>{CLASS_NAMES[c]}</span>' for c in shown))
        with gui.add_folder("layers"):
            self.layer_toggles = {}
            for name in self._layer_handles:
                box = gui.add_checkbox(name, name in ("camera path", "keyframes"))
                box.on_update(lambda _, n=name: self._set_layer_visible(n))
                self.layer_toggles[name] = box
        save = gui.add_button("save view as PNG")
        save.on_click(lambda event: self.save_view(event.client))
        if self.render_map is not None:
            render = gui.add_button("render this view (warpsplat)")
            render.on_click(lambda event: self._render_panel(event.client))
            self.render_image = gui.add_image(np.zeros((8, 8, 3), np.uint8),
                                              label="warpsplat render: RGB | depth | class (of the view when the page "
                                                    "opened; the button renders the view now)")
            self.server.on_client_connect(self._render_first_view)

    def _frame_initial_camera(self, splats: Splats) -> None:
        lo, hi = np.percentile(splats.centers, [2, 98], axis=0)
        centre, size = (lo + hi) / 2, float(np.max(hi - lo)) + 1e-3
        if self.scene.path is not None and len(self.scene.path):
            start = self.scene.path[0]
            self.server.initial_camera.position = tuple(start + np.array([0.0, 0.0, 0.6 * size]) - 0.4 * size
                                                        * (centre - start) / (np.linalg.norm(centre - start) + 1e-9))
        else:
            self.server.initial_camera.position = tuple(centre + np.array([-0.6 * size, -0.6 * size, 0.5 * size]))
        self.server.initial_camera.look_at = tuple(centre)
        self.server.initial_camera.up = (0.0, 0.0, 1.0)

    # -- layers -------------------------------------------------------------------------------------

    def _add_static_layers(self) -> None:
        self._layer_handles = {"camera path": [], "keyframes": []}
        self.set_cameras(self.scene.path, self.scene.keyframes)
        for name, pts in self.scene.layers.items():
            self._layer_handles[name] = [self.server.scene.add_point_cloud(
                f"/layers/{name.replace(' ', '_')}", pts.xyz, pts.rgb, point_size=POINT_SIZE, visible=False)]

    def set_cameras(self, path: Optional[np.ndarray], keyframes: list) -> None:
        """Show a camera path ``[F, 3]`` and keyframe frusta (replacing those shown)."""
        scene, handles = self.server.scene, self._layer_handles
        for h in handles["camera path"] + handles["keyframes"]:
            h.remove()
        toggles = getattr(self, "layer_toggles", {})
        shown = {n: toggles[n].value if n in toggles else True for n in ("camera path", "keyframes")}
        handles["camera path"], handles["keyframes"] = [], []
        if path is not None and len(path) > 1:
            p = np.asarray(path, np.float32)
            handles["camera path"].append(scene.add_line_segments("/path", np.stack([p[:-1], p[1:]], 1), PATH_COLOR,
                                                                  thickness=0.02, visible=shown["camera path"]))
        for k in keyframes:
            fov = 2 * math.atan(k.height / (2 * k.K[1, 1]))
            handles["keyframes"].append(scene.add_camera_frustum(
                f"/keyframes/{k.index:06d}", fov, k.width / k.height, scale=FRUSTUM_SCALE, image=k.rgb,
                wxyz=_quat_wxyz(k.c2w[:3, :3]), position=k.c2w[:3, 3], color=(255, 200, 0),
                visible=shown["keyframes"]))

    def set_scene(self, scene: RunScene) -> None:
        """Show a new state of the map and its cameras (the live mode's update)."""
        self.set_cameras(scene.path, scene.keyframes)
        self.set_splats(scene.splats)

    def _set_layer_visible(self, name: str) -> None:
        for h in self._layer_handles.get(name, []):
            h.visible = self.layer_toggles[name].value

    # -- splats -------------------------------------------------------------------------------------

    def set_splats(self, splats: Splats) -> None:
        """Show a new map (the slider's range follows its insertion frames)."""
        with self._lock:
            self._splats = splats
            frames = splats.frames[splats.frames >= 0]
            lo, hi = (int(frames.min()), int(frames.max())) if len(frames) else (-1, 0)
            at_end = self.time.value >= self.time.max
            self._quiet = True
            try:
                self.time.min, self.time.max = lo, max(hi, lo + 1)
                if at_end or self.time.value > self.time.max:
                    self.time.value = self.time.max
            finally:
                self._quiet = False
            self.refresh()

    def visible_mask(self) -> np.ndarray:
        """Gaussians the toggles and the time slider leave visible.  # [N] bool"""
        s = self._splats
        shown = np.ones(len(CLASS_NAMES) + 1, bool)  # a class without a toggle (and no class) stays shown
        for c, toggle in self.class_toggles.items():
            shown[c] = toggle.value
        cls = np.where((s.labels >= 0) & (s.labels < len(CLASS_NAMES)), s.labels, len(CLASS_NAMES))
        return shown[cls] & (s.frames <= self.time.value)

    def refresh(self) -> None:
        """Send the visible splats in the chosen colouring to every browser."""
        if self._quiet:
            return
        with self._lock:
            s = self._splats.subset(self.visible_mask())
            colours = s.colors(self.color_mode.value, self._eye())
            if self._splat_handle is not None:
                self._splat_handle.remove()
            self._splat_handle = self.server.scene.add_gaussian_splats(
                "/map", s.centers, s.covariances, colours, s.opacity[:, None])
            self.updates += 1
            self.info.content = f"{len(s):,} of {len(self._splats):,} Gaussians shown"

    def _eye(self) -> Optional[np.ndarray]:
        """The first browser's camera position (depth colouring), else the start of the camera path."""
        for client in self.server.get_clients().values():
            return np.asarray(client.camera.position)
        return None if self.scene.path is None or not len(self.scene.path) else self.scene.path[0]

    # -- views --------------------------------------------------------------------------------------

    def _client_camera(self, client, c2w: Optional[np.ndarray] = None) -> tuple[np.ndarray, np.ndarray, int, int]:
        """The browser's camera as (c2w [4, 4], K [3, 3], width, height) at ``RENDER_WIDTH``; with ``c2w``
        given, that pose at the browser's field of view and aspect."""
        from scipy.spatial.transform import Rotation

        cam = client.camera
        if c2w is None:
            w, x, y, z = cam.wxyz
            c2w = np.eye(4)
            c2w[:3, :3] = Rotation.from_quat([x, y, z, w]).as_matrix()
            c2w[:3, 3] = cam.position
        aspect = cam.image_width / max(cam.image_height, 1) if cam.image_height else 4 / 3
        width, height = RENDER_WIDTH, max(1, int(round(RENDER_WIDTH / aspect)))
        f = height / (2 * math.tan(cam.fov / 2))
        return c2w, np.array([[f, 0, width / 2], [0, f, height / 2], [0, 0, 1.0]]), width, height

    def initial_pose(self) -> np.ndarray:
        """The camera-to-world pose (OpenCV axes) of the server's initial camera.  # [4, 4] float64"""
        initial = self.server.initial_camera
        up = initial.up if initial.up is not None else (0.0, 0.0, 1.0)
        return look_at(initial.position, initial.look_at, up, dtype=torch.float64).numpy()

    def _render_first_view(self, client) -> None:
        """Fill the render panel once, when a browser's camera first reports (not on every move: a
        render takes a while on the CPU), with the initial camera: that first report can be viser's
        default pose, sent before the page read the initial camera while a large map loads (the page
        then shows the initial camera without reporting it, and a late report of the default may
        follow). The client's camera is set to the initial camera too (the depth colouring reads it)."""
        done = []

        def first(camera) -> None:
            if not done:
                done.append(True)
                camera.position, camera.look_at = self.server.initial_camera.position, self.server.initial_camera.look_at
                self._render_panel(client, self.initial_pose())

        client.camera.on_update(first)

    def _render_panel(self, client, c2w: Optional[np.ndarray] = None) -> None:
        """Render the browser's view (or the pose ``c2w [4, 4]`` at its field of view) into the panel."""
        rgb, depth, labels = self.render_map(self._splats, *self._client_camera(client, c2w))
        import matplotlib

        d = np.where(np.isfinite(depth), depth, np.nan)
        top = np.nanpercentile(d, 98) if np.isfinite(d).any() else 1.0
        dep = (matplotlib.colormaps["turbo"](np.nan_to_num(d / top, nan=0.0).clip(0, 1))[..., :3] * 255).astype(np.uint8)
        dep[~np.isfinite(d)] = 0
        cls = np.asarray(CLASS_COLORS, np.uint8)[np.clip(labels, 0, len(CLASS_COLORS) - 1)]
        rgb8 = (np.clip(rgb, 0, 1) * 255).astype(np.uint8) if rgb.dtype != np.uint8 else rgb
        self.render_image.image = np.concatenate([rgb8, dep, cls], 1)

    def save_view(self, client, path=None) -> Path:
        """The browser's current view as a PNG (in ``out_dir``, numbered), also offered as a download."""
        from PIL import Image

        cam = client.camera
        h, w = max(cam.image_height, 64), max(cam.image_width, 64)
        img = client.get_render(height=h, width=w, transport_format="png", timeout=30.0)
        path = Path(path) if path else self.out_dir / "views" / f"view_{len(self.saved):03d}_{time.strftime('%H%M%S')}.png"
        path.parent.mkdir(parents=True, exist_ok=True)
        Image.fromarray(img).save(path)
        self.saved.append(path)
        client.send_file_download(path.name, path.read_bytes())
        return path

    def stop(self) -> None:
        self.server.stop()
