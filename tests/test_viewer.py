"""The browser viewer for real: the server on a free loopback port, the page in headless Chromium
(Debian's package; skipped only where none is installed), waiting until the splats are drawn; the
screenshot must show the map's colours where a blank scene shows none. Plus loading any 3DGS PLY, bad
files failing before a server starts, and the insertion log of the mapper."""

from __future__ import annotations

import math
import subprocess
import sys
import time

import numpy as np
import pytest
import torch

from warpsplat.constants import CLASS_NAMES, LANDER, ROCK, SH_C0, SKY
from warpsplat.ply import write_ply
from warpsplat.viewer.browser import NOTICES_JS, Chromium, find_chromium, free_port
from warpsplat.viewer.drawn import map_pixel_fraction
from warpsplat.viewer.scene import load_run_scene, load_splats

RED, GREEN = np.array([230, 30, 30], np.uint8), np.array([30, 200, 40], np.uint8)


def foreign_ply(path, n_side=24, extra=False):
    """A standard 3DGS PLY as other tools write it (no sem_*, no label, extra SH rest columns): a red and
    a green square of splats side by side on z = 0. ``extra`` adds warpsplat's ``label`` (red: rock,
    green: lander) and insertion ``frame`` (red 0, green 3) columns."""
    x, y = np.meshgrid(np.linspace(-1, 1, n_side), np.linspace(-0.5, 0.5, n_side // 2))
    x, y = x.ravel(), y.ravel()
    n = len(x)
    rgb = np.where((x < 0)[:, None], RED / 255.0, GREEN / 255.0)
    cols = {"x": x, "y": y, "z": np.zeros(n), "nx": np.zeros(n), "ny": np.zeros(n), "nz": np.zeros(n)}
    cols.update({f"f_dc_{i}": (rgb[:, i] - 0.5) / SH_C0 for i in range(3)})
    cols.update({f"f_rest_{i}": np.zeros(n) for i in range(9)})
    cols["opacity"] = np.full(n, 4.0)
    cols.update({f"scale_{i}": np.full(n, math.log(s)) for i, s in enumerate((0.06, 0.06, 0.005))})
    cols.update({"rot_0": np.ones(n), "rot_1": np.zeros(n), "rot_2": np.zeros(n), "rot_3": np.zeros(n)})
    cols = {k: np.asarray(v, np.float32) for k, v in cols.items()}
    if extra:
        cols["label"] = np.where(x < 0, ROCK, LANDER).astype(np.uint8)
        cols["frame"] = np.where(x < 0, 0, 3).astype(np.int32)
    write_ply(path, cols)
    return rgb


def test_any_3dgs_ply_loads_with_its_colours_and_covariances(tmp_path):
    rgb = foreign_ply(tmp_path / "other.ply")
    s = load_splats(tmp_path / "other.ply")
    np.testing.assert_allclose(s.rgb, rgb, atol=1e-6)
    np.testing.assert_allclose(s.covariances[0], np.diag([0.06**2, 0.06**2, 0.005**2]), rtol=1e-5)
    np.testing.assert_allclose(s.opacity, 1 / (1 + math.exp(-4.0)), rtol=1e-6)
    assert (s.labels == -1).all() and (s.frames == -1).all()



def _rotmat(q):
    """Rotation matrices of quaternions ``q [N, 4]`` (w, x, y, z; normalised here), float64 numpy."""
    w, x, y, z = (q / np.linalg.norm(q, axis=1, keepdims=True)).T
    return np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
                     2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
                     2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], 1).reshape(-1, 3, 3)


def test_a_run_folders_map_shows_what_the_library_loads(tmp_path):
    """A random map saved as a run's map.ply (with the mapper's ``frame`` column): the viewer's splats are
    the library's loaded map (and the map that was saved), covariances R diag(s^2) R^T from numpy."""
    from warpsplat.constants import NUM_CLASSES
    from warpsplat.mapping.gaussian_map import GaussianMap

    gen = torch.Generator().manual_seed(3)
    n = 200
    gmap = GaussianMap()
    gmap.add(means=torch.randn(n, 3, generator=gen) * 5, colors=torch.rand(n, 3, generator=gen),
             log_scales=torch.randn(n, 3, generator=gen) - 3, semantic_logits=torch.randn(n, NUM_CLASSES, generator=gen),
             opacity_logits=torch.randn(n, generator=gen) * 2, quats=torch.randn(n, 4, generator=gen))
    frames = torch.randint(0, 50, (n,), generator=gen).numpy().astype(np.int32)
    write_ply(tmp_path / "map.ply", {**gmap.ply_columns(), "frame": frames})

    s = load_splats(tmp_path)  # the run folder (the viewer and load_map share one reader: compare to the saved map)
    np.testing.assert_array_equal(s.centers, gmap.means.detach().numpy())
    np.testing.assert_array_equal(s.raw["log_scales"], gmap.log_scales.detach().numpy())
    np.testing.assert_array_equal(s.raw["quats"], gmap.quats.detach().numpy())
    np.testing.assert_array_equal(s.raw["opacity_logits"], gmap.opacity_logits.detach().numpy())
    np.testing.assert_array_equal(s.labels, gmap.labels().numpy())
    np.testing.assert_allclose(s.rgb, gmap.colors.detach().numpy(), rtol=0, atol=1e-6)  # through f_dc and back
    q, log_s = gmap.quats.detach().double().numpy(), gmap.log_scales.detach().double().numpy()
    R = _rotmat(q)
    cov = R @ (np.exp(2 * log_s)[:, :, None] * R.transpose(0, 2, 1))
    np.testing.assert_allclose(s.covariances, cov, rtol=1e-5, atol=1e-9)
    np.testing.assert_allclose(s.opacity, 1 / (1 + np.exp(-gmap.opacity_logits.detach().double().numpy())), rtol=1e-6)
    np.testing.assert_array_equal(s.frames, frames)
    assert len(set(s.labels.tolist())) > 1  # the labels are the map's argmax, not one constant


def test_another_tools_ply_loads_alike_in_the_viewer_and_the_map(tmp_path):
    """Standard property names only, with f_rest_* (ignored): the same Gaussians both ways; warpsplat's
    ``label`` column alone (no sem_*) labels the splats."""
    from warpsplat.mapfile import load_map

    for extra in (False, True):
        rgb = foreign_ply(tmp_path / "other.ply", n_side=8, extra=extra)
        s, gmap = load_splats(tmp_path / "other.ply"), load_map(tmp_path / "other.ply")
        assert len(s) == len(gmap) == 32
        for centers, colours, logits in ((s.centers, s.rgb, s.raw["opacity_logits"]),
                                         (gmap.means.detach().numpy(), gmap.colors.detach().numpy(),
                                          gmap.opacity_logits.detach().numpy())):
            assert np.allclose(centers[:, 0].min(), -1) and np.allclose(centers[:, 0].max(), 1)  # what was written
            assert (centers[:, 2] == 0).all()
            np.testing.assert_allclose(colours, rgb, atol=1e-6)
            np.testing.assert_array_equal(logits, np.full(32, 4.0, np.float32))
        want_labels = np.where(s.centers[:, 0] < 0, ROCK, LANDER) if extra else np.full(32, -1)
        np.testing.assert_array_equal(s.labels, want_labels)


def test_bad_files_fail_with_the_file_named_and_no_server(tmp_path):
    with pytest.raises(FileNotFoundError, match="nothing.ply"):
        load_run_scene(tmp_path / "nothing.ply")
    with pytest.raises(FileNotFoundError, match="map.ply"):
        load_run_scene(tmp_path)  # a folder without a map
    write_ply(tmp_path / "points.ply", {"x": np.zeros(3, np.float32), "y": np.zeros(3, np.float32),
                                        "z": np.zeros(3, np.float32)})
    with pytest.raises(ValueError, match=r"points.ply: not a 3DGS PLY, missing properties \['f_dc_0'"):
        load_run_scene(tmp_path / "points.ply")
    (tmp_path / "junk.ply").write_bytes(b"not a ply at all")
    with pytest.raises(ValueError, match="junk.ply"):
        load_run_scene(tmp_path / "junk.ply")
    write_ply(tmp_path / "empty.ply", {k: np.zeros(0, np.float32) for k in
                                       ("x", "y", "z", "f_dc_0", "f_dc_1", "f_dc_2", "opacity", "scale_0", "scale_1",
                                        "scale_2", "rot_0", "rot_1", "rot_2", "rot_3")})
    with pytest.raises(ValueError, match="empty"):
        load_run_scene(tmp_path / "empty.ply")
    port = free_port()  # the command line exits 1 and never listens
    proc = subprocess.run([sys.executable, "-m", "warpsplat", "view", str(tmp_path / "points.ply"), "--port", str(port)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1 and "not a 3DGS PLY" in proc.stderr and "http://" not in proc.stdout
    assert proc.stdout.splitlines() == [f"loading {tmp_path / 'points.ply'}"]  # what it did before it failed


def _near(img, colour, tol=40):
    """Fraction of all pixels within ``tol`` of ``colour``."""
    return float((np.abs(img.astype(int) - colour.astype(int)).max(-1) <= tol).mean())


def _red_green(img):
    return map_pixel_fraction(img, RED[None]), map_pixel_fraction(img, GREEN[None])


def test_class_toggles_and_time_slider_choose_the_visible_splats(tmp_path):
    from warpsplat.viewer.app import MapViewer

    foreign_ply(tmp_path / "map.ply", extra=True)
    viewer = MapViewer(load_run_scene(tmp_path / "map.ply"), port=free_port(), out_dir=tmp_path)
    try:
        s = viewer._splats
        assert SKY not in viewer.class_toggles  # maps store no sky: no toggle for it
        assert sorted(viewer.class_toggles) == sorted(set(range(len(CLASS_NAMES))) - {SKY})
        assert (viewer.time.min, viewer.time.max, viewer.time.value) == (0, 3, 3)
        assert viewer.visible_mask().all()
        viewer.class_toggles[ROCK].value = False
        np.testing.assert_array_equal(viewer.visible_mask(), s.labels != ROCK)
        viewer.class_toggles[ROCK].value = True
        viewer.time.value = 2
        np.testing.assert_array_equal(viewer.visible_mask(), s.frames <= 2)
        assert viewer.info.content.startswith(f"{int((s.frames <= 2).sum()):,} of")
        for mode in ("rgb", "class", "height", "depth"):
            viewer.color_mode.value = mode  # every colouring is sent without error
        eye = np.array([-1.0, 0.0, 0.0])
        depth = s.colors("depth", eye)
        order = np.argsort(np.linalg.norm(s.centers - eye, axis=1))
        import matplotlib

        turbo = matplotlib.colormaps["turbo"]
        assert np.allclose(depth[order[0]], turbo(0.0)[:3], atol=1e-6) and np.allclose(depth[order[-1]], turbo(1.0)[:3], atol=1e-6)
        np.testing.assert_allclose(s.colors("class")[s.labels == LANDER][0], np.array([60, 200, 90]) / 255, atol=1e-6)
    finally:
        viewer.stop()


def test_a_map_with_sky_labelled_gaussians_gets_a_sky_toggle(tmp_path):
    """A model's soft labels can leave mapped Gaussians most likely sky: they get a toggle (and a legend
    entry) that hides them, where a map without any has none."""
    from warpsplat.ply import read_ply
    from warpsplat.viewer.app import MapViewer

    foreign_ply(tmp_path / "map.ply", extra=True)
    cols = read_ply(tmp_path / "map.ply")
    cols["label"] = np.where(np.arange(len(cols["label"])) % 5 == 0, SKY, cols["label"]).astype(np.uint8)
    write_ply(tmp_path / "sky.ply", cols)
    viewer = MapViewer(load_run_scene(tmp_path / "sky.ply"), port=free_port(), out_dir=tmp_path)
    try:
        assert sorted(viewer.class_toggles) == list(range(len(CLASS_NAMES)))  # the other classes' and sky's
        s = viewer._splats
        assert (s.labels == SKY).sum() == -(-len(s.labels) // 5)
        viewer.class_toggles[SKY].value = False
        np.testing.assert_array_equal(viewer.visible_mask(), s.labels != SKY)
    finally:
        viewer.stop()


def test_a_screenshot_is_judged_on_the_picture_it_returns(monkeypatch):
    """The page may finish drawing while its notices are dismissed: the verdict is the returned picture's."""
    from warpsplat.viewer import browser

    blank, drawn = np.zeros((4, 4, 3), np.uint8), np.full((4, 4, 3), 200, np.uint8)

    class Page:
        def __init__(self, captures):
            self.captures = captures

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            return False

        def screenshot_until(self, until, timeout, interval):
            return blank, until(blank)

        def dismiss_notices(self):
            return 1

        def capture(self):
            return self.captures.pop(0)

    chromium = object.__new__(browser.Chromium)
    for later, expected in ((drawn, True), (blank, False)):
        monkeypatch.setattr(chromium, "page", lambda url, later=later: Page([later]), raising=False)
        img, ok = chromium.screenshot("http://x", lambda im: im.mean() > 100)
        assert ok == expected and img is later


def test_a_screenshot_says_what_it_waits_for_before_the_browser_opens(tmp_path, monkeypatch, capsys):
    from types import SimpleNamespace

    from warpsplat.viewer import browser, cli, drawn

    said = []

    class Chromium:  # the real one: headless Chromium, tens of seconds on a CPU before the splats show
        def __enter__(self):
            said.append(capsys.readouterr().out)
            return self

        def __exit__(self, *exc):
            return False

        def screenshot(self, url, until, timeout):
            return np.zeros((4, 4, 3), np.uint8), True

    monkeypatch.setattr(browser, "Chromium", Chromium)
    monkeypatch.setattr(drawn, "drawn_predicate", lambda splats: None)
    viewer = SimpleNamespace(scene=SimpleNamespace(splats=[0] * 1234), server=SimpleNamespace(get_port=lambda: 1))
    assert cli._screenshot(viewer, SimpleNamespace(seconds=None, screenshot=str(tmp_path / "s.png"))) == 0
    assert said == ["opening the page in headless Chromium; waiting until its 1,234 Gaussians are drawn "
                    "(at most 180 s)\n"]


class ReportingCamera:
    """A browser's camera as viser's server holds it: the pose the page last reported (here viser's
    default, reported before the page read the initial camera), settable, with update callbacks."""

    def __init__(self):
        self.position, self.look_at = np.array([3.0, 3.0, 3.0]), np.zeros(3)
        self.wxyz, self.fov, self.image_width, self.image_height = np.array([1.0, 0, 0, 0]), 1.2, 900, 600
        self.callbacks = []

    def on_update(self, callback):
        self.callbacks.append(callback)

    def report(self):
        for callback in self.callbacks:
            callback(self)


def test_the_first_render_shows_the_initial_camera_whatever_the_page_reported_first(tmp_path):
    """The render panel's first picture is of the initial camera (the view the page shows once loaded),
    not of the default pose a page reports while a large map loads; the client's camera is moved there."""
    from types import SimpleNamespace

    from warpsplat.camera import look_at
    from warpsplat.viewer.app import MapViewer

    foreign_ply(tmp_path / "map.ply", extra=True)
    poses = []

    def render_map(splats, c2w, K, width, height):
        poses.append((c2w, K, width, height))
        return np.zeros((height, width, 3)), np.full((height, width), np.inf), np.zeros((height, width), np.uint8)

    viewer = MapViewer(load_run_scene(tmp_path / "map.ply"), port=free_port(), out_dir=tmp_path, render_map=render_map)
    try:
        initial = viewer.server.initial_camera
        client = SimpleNamespace(camera=ReportingCamera())
        viewer._render_first_view(client)
        client.camera.report()
        client.camera.report()  # a later report renders nothing more (a CPU render takes a while)
        assert len(poses) == 1
        c2w, K, width, height = poses[0]
        expected = look_at(initial.position, initial.look_at, (0.0, 0.0, 1.0), dtype=torch.float64).numpy()
        np.testing.assert_allclose(c2w, expected, atol=1e-9)
        assert (width, height) == (320, 213) and K[1, 1] == pytest.approx(213 / (2 * math.tan(1.2 / 2)))
        np.testing.assert_allclose(client.camera.position, initial.position)
        np.testing.assert_allclose(client.camera.look_at, initial.look_at)
        assert viewer.render_image.image.shape == (213, 3 * 320, 3)
    finally:
        viewer.stop()


@pytest.mark.skipif(find_chromium() is None, reason="no Chromium: 'make browser' installs Debian's package (as root)")
def test_browser_draws_the_splats_in_the_maps_colours(tmp_path, monkeypatch):
    import shutil
    import tempfile
    from pathlib import Path

    from warpsplat.viewer.app import MapViewer
    from warpsplat.viewer.render import map_renderer

    # the temporary folder Chromium sees, short as the system's (its socket paths must fit 108 bytes)
    temp = Path(tempfile.mkdtemp(prefix="ws-"))
    monkeypatch.setenv("TMPDIR", str(temp))
    monkeypatch.setattr(tempfile, "tempdir", None)  # gettempdir() reads TMPDIR again

    foreign_ply(tmp_path / "map.ply", extra=True)
    scene = load_run_scene(tmp_path / "map.ply")
    port = free_port()
    viewer = MapViewer(scene, port=port, out_dir=tmp_path, render_map=map_renderer())
    try:
        with Chromium(width=900, height=600) as browser, browser.page(f"http://127.0.0.1:{port}") as page:
            img, drawn = page.screenshot_until(lambda im: min(_red_green(im)) > 0.02, timeout=240)
            red, green = _red_green(img)
            assert drawn, f"splats not drawn in time: red {red:.3f}, green {green:.3f} of the canvas"
            assert img.std() > 10  # not blank
            # the warpsplat render panel was filled when the page opened, with no button pressed
            deadline = time.time() + 120
            while viewer.render_image.image.shape[:2] == (8, 8) and time.time() < deadline:
                time.sleep(0.5)
            assert viewer.render_image.image.shape[:2] != (8, 8), "the render panel is still the empty placeholder"
            # ... of the initial camera, which the page then shows and reports: its pose in viser's terms
            # is the one the panel rendered (warpsplat's look_at axes agree with viser's camera)
            from scipy.spatial.transform import Rotation

            client = next(iter(viewer.server.get_clients().values()))
            w, x, y, z = client.camera.wxyz
            np.testing.assert_allclose(client.camera.position, viewer.server.initial_camera.position, atol=1e-4)
            np.testing.assert_allclose(Rotation.from_quat([x, y, z, w]).as_matrix(), viewer.initial_pose()[:3, :3],
                                       atol=1e-4)
            # viser's notices (e.g. "Software WebGL rendering detected") are dismissed before a screenshot
            page.dismiss_notices()
            assert page.evaluate(NOTICES_JS + ".length") == 0
            # the save button, clicked in the page: the browser renders its view, the server writes a PNG
            page.click_button("save view as PNG")
            deadline = time.time() + 120
            while not viewer.saved and time.time() < deadline:
                time.sleep(0.5)
            assert viewer.saved, "no PNG saved after the click"
            client = next(iter(viewer.server.get_clients().values()))
            from PIL import Image

            shot = np.asarray(Image.open(viewer.saved[0]).convert("RGB"))
            assert min(map_pixel_fraction(shot, c[None]) for c in (RED, GREEN)) > 0.01
            # the warpsplat render of the browser's camera shows both halves too
            viewer._render_panel(client)
            panel = viewer.render_image.image
            rgb_part = panel[:, : panel.shape[1] // 3]
            assert min(_near(rgb_part, RED), _near(rgb_part, GREEN)) > 0.01
            # the time slider, moved on the server: the open page follows (frame <= 0: the red half only)
            viewer.time.value = 0
            img2, ok = page.screenshot_until(lambda im: _red_green(im)[0] > 0.02 and _red_green(im)[1] < 0.002,
                                             timeout=120)
            assert ok, f"after the time slider: red, green = {_red_green(img2)}"
            assert list(temp.iterdir()), "the browser's profile is not in the temporary folder"
        left = list(temp.iterdir())
        assert left == [], f"the browser left {left}"  # no org.chromium.Chromium.* folders, no profile
    finally:
        viewer.stop()
        shutil.rmtree(temp, ignore_errors=True)


def test_ground_truth_layer_is_a_strided_bounded_sample(tiny_traverse):
    """The viewer's ground-truth layer reads every k-th sample of the memory-mapped cloud (no whole-
    cloud load) and keeps at most the cap, in the classes' colours."""
    from warpsplat.constants import CLASS_COLORS
    from warpsplat.dataset import TraverseDataset
    from warpsplat.viewer.scene import ground_truth_layer

    ds = TraverseDataset(tiny_traverse)
    cols = ds.gt_point_columns()
    n = len(cols["x"])
    everything = ground_truth_layer(ds, max_points=n)
    assert len(everything.xyz) == n
    cap = n // 3
    layer = ground_truth_layer(ds, max_points=cap)
    step = -(-n // cap)
    assert len(layer.xyz) <= cap and len(layer.xyz) == len(range(0, n, step))
    np.testing.assert_array_equal(layer.xyz[:, 2], np.asarray(cols["z"][::step], np.float32))
    np.testing.assert_array_equal(layer.rgb, np.asarray(CLASS_COLORS, np.uint8)[np.asarray(cols["label"][::step])])
