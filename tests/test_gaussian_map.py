"""GaussianMap and SemanticPointCloud: growth, prune with optimiser state, memory report, checkpoints, PLY."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from warpsplat.constants import INITIAL_OPACITY, LANDER, MAP_MIN_CAPACITY, NUM_CLASSES, REGOLITH, ROCK, SKY
from warpsplat.mapping.gaussian_map import PARAM_NAMES, GaussianMap, attach_optimizer, read_map_ply, surface_class
from warpsplat.mapping.pointcloud import SemanticPointCloud
from warpsplat.ply import read_ply, write_ply

DEVICES = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])
SH_C0_REFERENCE = 0.5 / math.sqrt(math.pi)  # Y_0^0, written independently of the library constant
STANDARD_3DGS_ORDER = ["x", "y", "z", "nx", "ny", "nz", "f_dc_0", "f_dc_1", "f_dc_2", "opacity",
                       "scale_0", "scale_1", "scale_2", "rot_0", "rot_1", "rot_2", "rot_3"]


def random_batch(n: int, gen: torch.Generator, k: int = NUM_CLASSES) -> dict:
    return {
        "means": torch.randn(n, 3, generator=gen) * 5.0,
        "colors": torch.rand(n, 3, generator=gen),
        "log_scales": torch.randn(n, 3, generator=gen) - 3.0,
        "semantic_logits": torch.randn(n, k, generator=gen),
        "opacity_logits": torch.randn(n, generator=gen),
        "quats": torch.randn(n, 4, generator=gen),
    }


def surface_argmax(logits: torch.Tensor) -> np.ndarray:
    """The best class of each row of ``logits [N, NUM_CLASSES]`` but sky (a Gaussian's label).  # [N]"""
    surface = [c for c in range(NUM_CLASSES) if c != SKY]
    return np.array(surface)[logits.numpy()[:, surface].argmax(1)]


def filled_map(n: int, device: str, seed: int = 0) -> tuple[GaussianMap, dict]:
    gen = torch.Generator().manual_seed(seed)
    batch = random_batch(n, gen)
    gmap = GaussianMap(device=device)
    gmap.add(**batch)
    return gmap, batch


@pytest.mark.parametrize("device", DEVICES)
def test_many_small_adds_keep_every_row_and_grow_geometrically(device):
    gen = torch.Generator().manual_seed(1)
    gmap = GaussianMap(device=device)
    batches, starts, buffers = [], [], set()
    for _ in range(300):
        batch = random_batch(int(torch.randint(0, 40, (1,), generator=gen)), gen)
        r = gmap.add(**batch)
        starts.append((r.start, r.stop))
        batches.append(batch)
        buffers.add(gmap.means.data_ptr())
    total = sum(b["means"].shape[0] for b in batches)
    assert len(gmap) == total and gmap.capacity >= total
    # index ranges tile [0, total) in order
    assert starts[0][0] == 0 and all(a[1] == b[0] for a, b in zip(starts, starts[1:])) and starts[-1][1] == total
    for name in PARAM_NAMES:
        expected = torch.cat([b[name] for b in batches]).to(device)
        assert torch.equal(getattr(gmap, name).detach(), expected), name
        p = getattr(gmap, name)
        assert isinstance(p, torch.nn.Parameter) and p.is_leaf and p.requires_grad
    # doubling from MAP_MIN_CAPACITY: one buffer per doubling, not one per batch
    assert len(buffers) <= 2 + math.ceil(math.log2(max(total / MAP_MIN_CAPACITY, 1)))


def test_defaults_are_identity_rotation_and_initial_opacity():
    gmap = GaussianMap()
    gen = torch.Generator().manual_seed(2)
    b = random_batch(5, gen)
    gmap.add(b["means"], b["colors"], b["log_scales"], b["semantic_logits"])
    assert torch.equal(gmap.quats.detach(), torch.tensor([[1.0, 0.0, 0.0, 0.0]]).repeat(5, 1))
    assert torch.allclose(torch.sigmoid(gmap.opacity_logits.detach()), torch.full((5,), INITIAL_OPACITY))
    gmap.add(b["means"], b["colors"], b["log_scales"], b["semantic_logits"], opacity_logits=-2.0)
    assert torch.equal(gmap.opacity_logits.detach()[5:], torch.full((5,), -2.0))
    assert gmap.add(b["means"][:0], b["colors"][:0], b["log_scales"][:0], b["semantic_logits"][:0]) == range(10, 10)


def test_add_rejects_bad_input_naming_the_argument():
    gen = torch.Generator().manual_seed(3)
    b = random_batch(4, gen)
    gmap = GaussianMap()
    cases = [
        ({"means": b["means"][:, :2]}, ValueError, "means"),
        ({"means": b["means"].long()}, TypeError, "means"),
        ({"colors": b["colors"][:3]}, ValueError, "colors"),
        ({"colors": b["colors"] + 1.0}, ValueError, "colors"),
        ({"log_scales": torch.full((4, 3), float("nan"))}, ValueError, "log_scales"),
        ({"semantic_logits": b["semantic_logits"][:, :3]}, ValueError, "semantic_logits"),
        ({"opacity_logits": torch.zeros(4, 1)}, ValueError, "opacity_logits"),
        ({"opacity_logits": float("inf")}, ValueError, "opacity_logits"),
        ({"quats": torch.zeros(4, 4)}, ValueError, "quats"),
        ({"means": b["means"].tolist()}, TypeError, "means"),
    ]
    for override, err, name in cases:
        with pytest.raises(err, match=name):
            gmap.add(**{**b, **override})
    assert len(gmap) == 0
    gmap.add(**b)
    with pytest.raises(TypeError, match="keep_mask"):
        gmap.prune(torch.ones(4))
    with pytest.raises(ValueError, match="keep_mask"):
        gmap.prune(torch.ones(5, dtype=torch.bool))


def adam_reference(p, g, m, v, step, lr, b1=0.9, b2=0.999, eps=1e-8):
    """One Adam step written out (Kingma & Ba), from the state before the step."""
    m = b1 * m + (1 - b1) * g
    v = b2 * v + (1 - b2) * g * g
    m_hat, v_hat = m / (1 - b1**step), v / (1 - b2**step)
    return p - lr * m_hat / (v_hat.sqrt() + eps), m, v


def random_grads(gmap: GaussianMap, gen: torch.Generator) -> dict:
    grads = {}
    for name, p in gmap.named_parameters().items():
        grads[name] = torch.randn(p.shape, generator=gen, dtype=p.dtype).to(p.device)
        p.grad = grads[name].clone()
    return grads


@pytest.mark.parametrize("device", DEVICES)
def test_prune_and_add_keep_rows_and_adam_state_consistent(device):
    gmap, _ = filled_map(50, device)
    lrs = {name: 0.01 * (i + 1) for i, name in enumerate(PARAM_NAMES)}
    opt = torch.optim.Adam([{"params": [p], "lr": lrs[n]} for n, p in gmap.named_parameters().items()])
    attach_optimizer(gmap, opt)
    gen = torch.Generator().manual_seed(4)
    for _ in range(2):
        random_grads(gmap, gen)
        opt.step()
    before = {n: p.detach().clone() for n, p in gmap.named_parameters().items()}
    state = {n: {k: v.clone() for k, v in opt.state[p].items()} for n, p in gmap.named_parameters().items()}

    keep = torch.rand(50, generator=gen) > 0.4
    assert gmap.prune(keep) == int((~keep).sum())
    keep_d = keep.to(device)
    for group, (name, p) in zip(opt.param_groups, gmap.named_parameters().items()):
        assert group["params"][0] is p and group["lr"] == lrs[name]
        assert torch.equal(p.detach(), before[name][keep_d])
        assert torch.equal(opt.state[p]["exp_avg"], state[name]["exp_avg"][keep_d])
        assert torch.equal(opt.state[p]["exp_avg_sq"], state[name]["exp_avg_sq"][keep_d])
        assert float(opt.state[p]["step"]) == 2.0

    # append rows: their moments start at zero, the kept rows' history is untouched
    m_kept = int(keep.sum())
    gmap.add(**random_batch(7, gen))
    for name, p in gmap.named_parameters().items():
        assert torch.equal(opt.state[p]["exp_avg"][:m_kept], state[name]["exp_avg"][keep_d])
        assert torch.count_nonzero(opt.state[p]["exp_avg"][m_kept:]) == 0
        assert torch.count_nonzero(opt.state[p]["exp_avg_sq"][m_kept:]) == 0

    # the next step equals Adam written out from that state (old rows with history, new rows without)
    p_before = {n: p.detach().clone() for n, p in gmap.named_parameters().items()}
    s_before = {n: {k: v.clone() for k, v in opt.state[p].items()} for n, p in gmap.named_parameters().items()}
    grads = random_grads(gmap, gen)
    opt.step()
    for name, p in gmap.named_parameters().items():
        want, _, _ = adam_reference(p_before[name].double(), grads[name].double(), s_before[name]["exp_avg"].double(),
                                    s_before[name]["exp_avg_sq"].double(), 3, lrs[name])
        torch.testing.assert_close(p.detach().double(), want, rtol=1e-5, atol=1e-6)


def test_optimizer_state_growth_is_amortised_and_hook_can_be_removed():
    gmap, _ = filled_map(10, "cpu")
    opt = torch.optim.Adam(gmap.parameters(), lr=1e-3)
    handle = attach_optimizer(gmap, opt)
    gen = torch.Generator().manual_seed(5)
    random_grads(gmap, gen)
    opt.step()
    buffers = set()
    for _ in range(200):
        gmap.add(**random_batch(20, gen))
        buffers.add(opt.state[gmap.means]["exp_avg"].data_ptr())
    assert len(opt.state[gmap.means]["exp_avg"]) == len(gmap) == 4010
    assert len(buffers) <= 2 + math.ceil(math.log2(4010 / MAP_MIN_CAPACITY))
    handle.remove()
    stale = gmap.means
    gmap.add(**random_batch(3, gen))
    assert opt.param_groups[0]["params"][0] is stale and gmap.means is not stale


def test_pending_gradients_follow_add_and_prune():
    gmap, _ = filled_map(6, "cpu")
    gen = torch.Generator().manual_seed(6)
    grads = random_grads(gmap, gen)
    gmap.add(**random_batch(2, gen))
    for name, p in gmap.named_parameters().items():
        assert torch.equal(p.grad[:6], grads[name]) and torch.count_nonzero(p.grad[6:]) == 0
    keep = torch.tensor([True, False, True, True, False, True, False, True])
    full = {n: p.grad.clone() for n, p in gmap.named_parameters().items()}
    gmap.prune(keep)
    for name, p in gmap.named_parameters().items():
        assert torch.equal(p.grad, full[name][keep])


def test_frozen_parameter_stays_frozen():
    gmap, _ = filled_map(4, "cpu")
    gmap.semantic_logits.requires_grad_(False)
    gmap.add(**random_batch(3, torch.Generator().manual_seed(7)))
    assert not gmap.semantic_logits.requires_grad and gmap.means.requires_grad


def test_memory_report_matches_tensor_sizes():
    gmap, batch = filled_map(123, "cpu")
    report = gmap.memory_report()
    assert report["num_gaussians"] == 123
    for name in PARAM_NAMES:
        t = batch[name]
        assert report["attributes"][name]["count"] == t.numel()
        assert report["attributes"][name]["bytes"] == t.numel() * 4  # float32
    assert report["total_bytes"] == 123 * 4 * (3 + 4 + 3 + 1 + 3 + NUM_CLASSES)
    assert report["bytes_per_gaussian"] == 4 * (14 + NUM_CLASSES)
    assert report["allocated_bytes"] >= report["total_bytes"]
    empty = GaussianMap().memory_report()
    assert empty["total_bytes"] == 0 and empty["bytes_per_gaussian"] == 0.0


@pytest.mark.parametrize("device", DEVICES)
def test_save_load_and_state_dict_round_trip(tmp_path, device):
    gmap, _ = filled_map(40, device)
    gmap.prune(torch.arange(40) % 3 != 0)
    path = tmp_path / "map.pt"
    gmap.save(path)
    loaded = GaussianMap.load(path, device=device)
    assert len(loaded) == len(gmap)
    for name in PARAM_NAMES:
        assert torch.equal(getattr(loaded, name).detach(), getattr(gmap, name).detach())
    # load_state_dict into a map with an optimiser: the optimiser follows, its state restarts
    other, _ = filled_map(5, device, seed=9)
    opt = torch.optim.Adam(other.parameters(), lr=1e-3)
    attach_optimizer(other, opt)
    random_grads(other, torch.Generator().manual_seed(8))
    opt.step()
    other.load_state_dict(gmap.state_dict())
    assert all(a is b for a, b in zip(opt.param_groups[0]["params"], other.parameters()))
    assert all(len(opt.state[p]) == 0 for p in other.parameters())
    assert torch.equal(other.means.detach(), gmap.means.detach())
    other.add(**random_batch(3, torch.Generator().manual_seed(10)))  # a loaded map keeps growing
    assert len(other) == len(gmap) + 3
    with pytest.raises(ValueError, match="num_classes"):
        GaussianMap(num_classes=3).load_state_dict(gmap.state_dict())


def ply_header(path) -> list[str]:
    lines = []
    with open(path, "rb") as f:
        for raw in f:
            line = raw.decode("ascii").strip()
            lines.append(line)
            if line == "end_header":
                return lines
    raise AssertionError("no end_header")


def test_export_ply_layout_values_and_round_trip(tmp_path):
    gmap, batch = filled_map(64, "cpu")
    path = tmp_path / "map.ply"
    gmap.export_ply(path)
    header = ply_header(path)
    assert header[:3] == ["ply", "format binary_little_endian 1.0", "element vertex 64"]
    props = [line.split() for line in header if line.startswith("property")]
    names = [p[2] for p in props]
    assert names == STANDARD_3DGS_ORDER + [f"sem_{k}" for k in range(NUM_CLASSES)] + ["label"]
    assert all(p[1] == "float" for p in props[:-1]) and props[-1][1] == "uchar"

    cols = read_ply(path)
    xyz = np.stack([cols["x"], cols["y"], cols["z"]], 1)
    np.testing.assert_allclose(xyz, batch["means"].numpy(), rtol=0, atol=1e-6)
    assert not np.any(cols["nx"]) and not np.any(cols["ny"]) and not np.any(cols["nz"])
    f_dc = np.stack([cols[f"f_dc_{i}"] for i in range(3)], 1)
    np.testing.assert_allclose(f_dc, (batch["colors"].numpy() - 0.5) / SH_C0_REFERENCE, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(cols["opacity"], batch["opacity_logits"].numpy())
    np.testing.assert_allclose(np.stack([cols[f"scale_{i}"] for i in range(3)], 1), batch["log_scales"].numpy())
    np.testing.assert_allclose(np.stack([cols[f"rot_{i}"] for i in range(4)], 1), batch["quats"].numpy())
    np.testing.assert_array_equal(cols["label"], surface_argmax(batch["semantic_logits"]))

    loaded = GaussianMap.load_ply(path)
    assert loaded.num_classes == NUM_CLASSES and len(loaded) == 64
    for name in PARAM_NAMES:
        torch.testing.assert_close(getattr(loaded, name).detach(), batch[name], rtol=0, atol=2e-6)


def test_load_ply_of_a_plain_3dgs_file(tmp_path):
    """A file from another tool: SH rest coefficients, no semantics, a colour outside [0, 1]."""
    n = 5
    rng = np.random.default_rng(0)
    cols = {name: rng.normal(size=n).astype(np.float32) for name in STANDARD_3DGS_ORDER}
    cols["f_dc_0"][0] = 10.0  # rgb = 0.5 + 10 * C0 > 1
    cols.update({f"f_rest_{i}": rng.normal(size=n).astype(np.float32) for i in range(9)})
    write_ply(tmp_path / "plain.ply", cols)
    gmap = GaussianMap.load_ply(tmp_path / "plain.ply")
    assert gmap.num_classes == NUM_CLASSES and torch.count_nonzero(gmap.semantic_logits) == 0
    assert float(gmap.colors.detach()[0, 0]) == 1.0
    want_green = np.clip(cols["f_dc_1"].astype(np.float64) * SH_C0_REFERENCE + 0.5, 0, 1)
    np.testing.assert_allclose(gmap.colors.detach()[:, 1].numpy(), want_green, atol=1e-6)
    del cols["rot_3"]
    write_ply(tmp_path / "broken.ply", cols)
    with pytest.raises(ValueError, match="rot_3"):
        GaussianMap.load_ply(tmp_path / "broken.ply")


def test_export_points_ply(tmp_path):
    gmap, batch = filled_map(30, "cpu")
    gmap.export_points_ply(tmp_path / "points.ply")
    cols = read_ply(tmp_path / "points.ply")
    assert list(cols) == ["x", "y", "z", "red", "green", "blue", "label"]
    rgb = np.stack([cols["red"], cols["green"], cols["blue"]], 1)
    assert rgb.dtype == np.uint8
    np.testing.assert_array_equal(rgb, np.rint(batch["colors"].numpy().astype(np.float64) * 255).astype(np.uint8))
    np.testing.assert_allclose(cols["z"], batch["means"][:, 2].numpy())
    np.testing.assert_array_equal(cols["label"], surface_argmax(batch["semantic_logits"]))


# --- the point-cloud baseline ------------------------------------------------------------------


@pytest.mark.parametrize("device", DEVICES)
def test_point_cloud_accumulates_reports_and_round_trips(tmp_path, device):
    gen = torch.Generator().manual_seed(11)
    cloud = SemanticPointCloud(device=device)
    pts, rgb, lab = [], [], []
    for i in range(50):
        n = int(torch.randint(0, 60, (1,), generator=gen))
        p = torch.randn(n, 3, generator=gen)
        if i % 2:
            c = torch.randint(0, 256, (n, 3), generator=gen).to(torch.uint8)
            labels = torch.randint(0, NUM_CLASSES, (n,), generator=gen)
            cloud.add(p, c, labels)
        else:
            cf = torch.rand(n, 3, generator=gen)
            probs = torch.rand(n, NUM_CLASSES, generator=gen)
            cloud.add(p, cf, probs)
            c, labels = torch.from_numpy(np.rint(cf.numpy().astype(np.float64) * 255).astype(np.uint8)), probs.argmax(1)
        pts.append(p), rgb.append(c), lab.append(labels)
    pts, rgb, lab = torch.cat(pts), torch.cat(rgb), torch.cat(lab)
    assert torch.equal(cloud.points.cpu(), pts) and torch.equal(cloud.colors.cpu(), rgb)
    assert torch.equal(cloud.labels.cpu().long(), lab)

    report = cloud.memory_report()
    n = len(pts)
    assert report["num_points"] == n and report["total_bytes"] == n * (12 + 3 + 1)
    assert [report["attributes"][k]["bytes"] for k in ("points", "colors", "labels")] == [12 * n, 3 * n, n]
    assert report["bytes_per_point"] == 16.0

    cloud.save(tmp_path / "cloud.pt")
    again = SemanticPointCloud.load(tmp_path / "cloud.pt", device=device)
    assert all(torch.equal(getattr(again, k), getattr(cloud, k)) for k in ("points", "colors", "labels"))
    cloud.export_points_ply(tmp_path / "cloud.ply")
    from_ply = SemanticPointCloud.load_points_ply(tmp_path / "cloud.ply")
    assert all(torch.equal(getattr(from_ply, k), getattr(cloud, k).cpu()) for k in ("points", "colors", "labels"))


def test_point_cloud_rejects_bad_input():
    cloud = SemanticPointCloud()
    p = torch.zeros(3, 3)
    with pytest.raises(ValueError, match="labels"):
        cloud.add(p, torch.zeros(3, 3, dtype=torch.uint8), torch.tensor([0, 1, NUM_CLASSES]))
    with pytest.raises(ValueError, match="colors"):
        cloud.add(p, torch.full((3, 3), 2.0), torch.zeros(3, dtype=torch.long))
    with pytest.raises(ValueError, match="points"):
        cloud.add(torch.full((3, 3), float("nan")), torch.zeros(3, 3), torch.zeros(3, dtype=torch.long))
    with pytest.raises(TypeError, match="labels"):
        cloud.add(p, torch.zeros(3, 3), torch.zeros(3, dtype=torch.bool))
    assert len(cloud) == 0


def test_a_gaussians_class_is_a_surface_class_never_sky(tmp_path, device):
    """labels() (and the map PLY's reader) take the argmax of the semantic logits over the surface
    classes: a Gaussian whose sky logit is the largest (its surface classes' logits all pushed below
    it, as where views disagree) takes its best surface class; another class list, the plain argmax."""
    gmap = GaussianMap(device=device)
    logits = torch.full((3, NUM_CLASSES), -8.0)
    logits[0, ROCK] = 2.0  # a plain rock
    logits[1, SKY], logits[1, LANDER], logits[1, REGOLITH] = -0.65, -0.71, -0.9  # sky on top, lander next
    logits[2, SKY] = 5.0  # sky far on top, the surface classes tied: the first of them
    gmap.add(torch.zeros(3, 3), torch.full((3, 3), 0.5), torch.full((3, 3), -3.0), logits)
    assert gmap.labels().tolist() == [ROCK, LANDER, REGOLITH]
    assert gmap.semantic_logits.detach().argmax(1).tolist() == [ROCK, SKY, SKY]  # the logits are kept as they are
    gmap.export_ply(tmp_path / "map.ply")
    assert read_map_ply(tmp_path / "map.ply")["labels"].tolist() == [ROCK, LANDER, REGOLITH]
    probs = torch.softmax(logits, 1).reshape(1, 3, NUM_CLASSES)  # rendered pixels' class probabilities
    assert surface_class(probs).tolist() == [[ROCK, LANDER, REGOLITH]]
    other = GaussianMap(num_classes=3, device=device)
    other.add(torch.zeros(1, 3), torch.full((1, 3), 0.5), torch.full((1, 3), -3.0), torch.tensor([[0.0, 0.0, 1.0]]))
    assert other.labels().tolist() == [SKY]  # class 2 of a 3-class map is no sky
