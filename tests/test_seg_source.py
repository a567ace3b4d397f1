"""The segmentation semantic sources ("model:DIR", the shipped "manet"), the mapper keeping their
probabilities (quantised keyframes, soft-target semantic loss, resumable), and ``warpsplat map
--semantics model:DIR`` on the tiny traverse."""

import math

import pytest
import torch
from seg_helpers import tiny_model_kwargs

from warpsplat.cli import main
from warpsplat.constants import NUM_CLASSES
from warpsplat.dataset import TraverseDataset
from warpsplat.frame import Frame
from warpsplat.mapping.config import MapperConfig
from warpsplat.mapping.keyframes import KeyframeBuffer, dequantize_probs, quantize_probs
from warpsplat.mapping.losses import semantic_nll_loss
from warpsplat.mapping.mapper import Mapper, semantic_target
from warpsplat.perception.segmentation.model import SegmentationModel
from warpsplat.perception.segmentation.source import (SHIPPED_MODEL_NAME, ModelSemantics,
                                                      shipped_model_available)
from warpsplat.perception.semantics import SEMANTIC_SOURCES, check_semantic_source, make_semantic_source


@pytest.fixture(scope="module")
def model_dir(tmp_path_factory):
    torch.manual_seed(0)
    m = SegmentationModel(**tiny_model_kwargs("unet"))
    for p in m.parameters():
        p.data.add_(0.1 * torch.randn_like(p))
    return m.save(tmp_path_factory.mktemp("seg") / "unet", dtype=torch.float32)


@pytest.fixture(scope="module")
def traverse(tiny_traverse):
    return tiny_traverse


def test_model_source_gives_probabilities_that_sum_to_one_and_their_argmax(model_dir, traverse):
    ds = TraverseDataset(traverse)
    source = make_semantic_source(f"model:{model_dir}", device="cpu")
    assert isinstance(source, ModelSemantics) and source.has_probabilities
    sem = source(ds[0])
    assert sem.probs.shape == (ds.height, ds.width, NUM_CLASSES) and sem.probs.dtype == torch.float32
    torch.testing.assert_close(sem.probs.sum(-1), torch.ones(ds.height, ds.width))
    assert sem.labels.dtype == torch.uint8 and torch.equal(sem.labels, sem.probs.argmax(-1).to(torch.uint8))
    assert len(sem.labels.unique()) > 1  # a non-trivial model
    both = source.batch([ds[0], ds[1]])
    torch.testing.assert_close(both[0].probs, sem.probs, atol=1e-4, rtol=0)
    ref = SegmentationModel.load(model_dir).probabilities(ds[1].rgb)[0]
    torch.testing.assert_close(both[1].probs, ref, atol=1e-4, rtol=0)


def test_bad_sources_name_the_argument(model_dir, tmp_path):
    with pytest.raises(ValueError, match="semantic source must be one of"):
        make_semantic_source("model:")
    with pytest.raises(ValueError, match="semantic source must be one of"):
        check_semantic_source("segnet")
    with pytest.raises(FileNotFoundError, match="missing"):
        make_semantic_source(f"model:{tmp_path / 'missing'}")
    with pytest.raises(ValueError, match="num_classes"):
        ModelSemantics(model_dir, device="cpu", num_classes=5)
    with pytest.raises(TypeError, match="frame"):
        ModelSemantics(model_dir, device="cpu")(torch.zeros(4, 4, 3))


def test_the_shipped_model_is_registered_when_it_ships():
    assert (SHIPPED_MODEL_NAME in SEMANTIC_SOURCES) == shipped_model_available()
    if shipped_model_available():
        source = make_semantic_source(SHIPPED_MODEL_NAME, device="cpu")
        rgb = torch.randint(0, 256, (24, 40, 3), dtype=torch.uint8)
        sem = source(Frame(index=0, rgb=rgb, c2w=torch.eye(4), K=torch.eye(3)))
        torch.testing.assert_close(sem.probs.sum(-1), torch.ones(24, 40))


def test_quantised_probabilities_round_trip_within_half_a_level():
    p = torch.softmax(3 * torch.randn(5, 7, NUM_CLASSES, dtype=torch.float64), -1)
    q = quantize_probs(p)
    assert q.dtype == torch.uint8
    back = dequantize_probs(q)
    torch.testing.assert_close(back.sum(-1), torch.ones(5, 7))
    assert (back.double() - p).abs().max() < 4.0 / 255  # half a level, plus the renormalisation


def _frame(H=12, W=16, seed=0):
    g = torch.Generator().manual_seed(seed)
    c2w = torch.eye(4)
    K = torch.tensor([[20.0, 0, W / 2], [0, 20.0, H / 2], [0, 0, 1]])
    rgb = torch.randint(0, 256, (H, W, 3), dtype=torch.uint8, generator=g)
    depth = 2.0 + torch.rand(H, W, generator=g)
    probs = torch.softmax(2 * torch.randn(H, W, NUM_CLASSES, generator=g), -1)
    probs[..., 2] = 0.0  # no sky: every pixel is dense
    return Frame(index=0, rgb=rgb, c2w=c2w, K=K, depth=depth), probs / probs.sum(-1, keepdim=True)


def test_the_mapper_keeps_probabilities_and_fits_them_as_soft_targets():
    frame, probs = _frame()
    mapper = Mapper(MapperConfig(voxel_size=0.2, iterations_per_frame=0, final_iterations=0), device="cpu")
    mapper.add_frame(frame, labels=probs)
    kf = mapper.keyframes[0]
    assert kf.probs.dtype == torch.uint8 and torch.equal(kf.probs, quantize_probs(probs))
    assert torch.equal(kf.labels, probs.argmax(-1).to(torch.uint8))
    target = semantic_target(kf)
    torch.testing.assert_close(target, dequantize_probs(kf.probs))
    # the loss: mean over dense pixels of -sum_k q_k log p_k, by hand
    pred = torch.softmax(torch.randn(*probs.shape, dtype=torch.float64), -1)
    dense = torch.ones(probs.shape[:2], dtype=torch.bool)
    dense[0] = False
    by_hand = sum(-sum(float(target[v, u, k]) * math.log(float(pred[v, u, k])) for k in range(NUM_CLASSES))
                  for v in range(1, probs.shape[0]) for u in range(probs.shape[1])) / int(dense.sum())
    assert semantic_nll_loss(pred, target, dense).item() == pytest.approx(by_hand, rel=1e-6)
    # ground-truth ids stay as they were: no probabilities kept
    gt_frame, _ = _frame(seed=1)
    mapper.add_frame(gt_frame, labels=torch.zeros(12, 16, dtype=torch.uint8))
    assert mapper.keyframes[1].probs is None and torch.equal(semantic_target(mapper.keyframes[1]),
                                                             mapper.keyframes[1].labels)
    mapper.optimize(2)  # soft and hard targets side by side


def test_keyframe_states_keep_probabilities_and_old_states_still_load():
    frame, probs = _frame()
    buf = KeyframeBuffer(4, 2)
    buf.add(Frame(index=0, rgb=frame.rgb, c2w=frame.c2w, K=frame.K, depth=frame.depth,
                  labels=probs.argmax(-1).to(torch.uint8), probs=quantize_probs(probs)))
    state = buf.state_dict()
    again = KeyframeBuffer(4, 2)
    again.load_state_dict(state)
    assert torch.equal(again[0].probs, buf[0].probs)
    for f in state["frames"]:
        del f["probs"]  # a checkpoint written before keyframes kept probabilities
    old = KeyframeBuffer(4, 2)
    old.load_state_dict(state)
    assert old[0].probs is None and torch.equal(old[0].labels, buf[0].labels)
    with pytest.raises(ValueError, match="probs"):
        Frame(index=0, rgb=frame.rgb, c2w=frame.c2w, K=frame.K, probs=torch.zeros(3, 3, 6)).validate()


def test_map_cli_runs_with_a_model_as_semantic_source(model_dir, traverse, tmp_path):
    run = tmp_path / "run"
    code = main(["map", str(traverse), "--out", str(run), "--semantics", f"model:{model_dir}", "--voxel-size", "0.2",
                 "--iterations-per-frame", "1", "--final-iterations", "2", "--mode", "sync", "--device", "cpu",
                 "--no-progress"])
    assert code == 0 and (run / "map.ply").is_file()
    import json
    assert json.loads((run / "run.json").read_text())["semantic_source"] == f"model:{model_dir}"
    assert main(["map", str(traverse), "--out", str(tmp_path / "y"), "--semantics", f"model:{tmp_path / 'none'}",
                 "--no-progress"]) == 1
    with pytest.raises(SystemExit):  # argparse refuses the value, naming --semantics
        main(["map", str(traverse), "--out", str(tmp_path / "x"), "--semantics", "model:", "--no-progress"])
