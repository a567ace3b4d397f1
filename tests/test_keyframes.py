"""KeyframeBuffer: cap and eviction policy, sampling mixture frequencies, determinism, checkpoints."""

from __future__ import annotations

import io
import math

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from warpsplat.camera import intrinsics
from warpsplat.frame import Frame
from warpsplat.mapping.keyframes import KeyframeBuffer, eviction_choice

H, W = 6, 8


def make_frame(index: int, position=(0.0, 0.0, 0.0), rotvec=(0.0, 0.0, 0.0), with_right=False) -> Frame:
    c2w = torch.eye(4, dtype=torch.float64)
    c2w[:3, :3] = torch.from_numpy(Rotation.from_rotvec(rotvec).as_matrix())
    c2w[:3, 3] = torch.tensor(position, dtype=torch.float64)
    gen = torch.Generator().manual_seed(index)
    return Frame(index=index, rgb=torch.randint(0, 256, (H, W, 3), generator=gen, dtype=torch.uint8), c2w=c2w,
                 K=intrinsics(10.0, 10.0, W / 2, H / 2), timestamp=0.1 * index,
                 right=torch.zeros(H, W, 3, dtype=torch.uint8) if with_right else None,
                 depth=torch.rand(H, W, generator=gen) * 10, labels=torch.randint(0, 6, (H, W), generator=gen).to(torch.uint8))


def eviction_reference(c2w: np.ndarray, candidates: int, rotation_weight: float) -> int:
    """The policy written out with loops and scipy rotations: among the first ``candidates`` poses,
    the smallest sum of distances to the two nearest other candidates, the oldest on ties."""
    best, best_score = 0, math.inf
    for i in range(candidates):
        d = []
        for j in range(candidates):
            if j != i:
                angle = Rotation.from_matrix(c2w[i, :3, :3].T @ c2w[j, :3, :3]).magnitude()
                d.append(np.linalg.norm(c2w[i, :3, 3] - c2w[j, :3, 3]) + rotation_weight * angle)
        score = sum(sorted(d)[:2])
        if score < best_score - 1e-12:
            best, best_score = i, score
    return best


def test_eviction_choice_matches_the_written_out_policy_on_random_poses():
    rng = np.random.default_rng(0)
    for trial in range(20):
        m = int(rng.integers(3, 12))
        c2w = np.tile(np.eye(4), (m, 1, 1))
        c2w[:, :3, :3] = Rotation.random(m, random_state=trial).as_matrix()
        c2w[:, :3, 3] = rng.normal(size=(m, 3)) * 3
        candidates = int(rng.integers(1, m))
        weight = float(rng.uniform(0, 2))
        assert eviction_choice(torch.from_numpy(c2w), candidates, weight) == eviction_reference(c2w, candidates, weight)


def test_cap_is_respected_and_the_newest_window_always_stays():
    buf = KeyframeBuffer(capacity=10, recent_window=3)
    for i in range(50):
        buf.add(make_frame(i, position=(float(i), 0.0, 0.0)))
        assert len(buf) == min(i + 1, 10)
        assert buf.frame_indices[-3:] == list(range(max(0, i - 2), i + 1))
        assert buf.frame_indices == sorted(buf.frame_indices)
    assert buf.num_added == 50 and buf.num_evicted == 40


def test_a_revisited_place_drops_the_older_duplicate():
    for weight, dropped in ((0.0, 2), (10.0, 3)):
        buf = KeyframeBuffer(capacity=5, recent_window=1, rotation_weight=weight)
        for i in range(5):
            assert buf.add(make_frame(i, position=(2.0 * i, 0.0, 0.0))) is None
        # frame 5 revisits frame 2's place turned by 90 degrees; while it is in the recent window the
        # old frames alone decide: 1, 2, 3 tie at 2 + 2 m and the oldest goes
        assert buf.add(make_frame(5, position=(4.0, 0.0, 0.0), rotvec=(0.0, 0.0, math.pi / 2))) == 1
        # once frame 5 leaves the window, its twin frame 2 goes if rotation is free; at 10 m/rad the two
        # views differ by 15.7 m and frame 3 (2 + 2 m to frames 2 and 4) is the most covered
        assert buf.add(make_frame(6, position=(20.0, 0.0, 0.0))) == dropped


def test_a_long_traverse_is_thinned_uniformly_not_first_in_first_out():
    n, capacity, window = 300, 20, 4
    buf = KeyframeBuffer(capacity=capacity, recent_window=window)
    for i in range(n):
        buf.add(make_frame(i, position=(float(i), 0.0, 0.0)))
    kept = np.array(buf.frame_indices)
    assert kept[0] == 0  # the start of the traverse stays represented
    # every stretch of the traverse keeps a keyframe: no gap beyond twice the ideal even spacing
    assert np.diff(kept).max() <= 2 * (n - 1) / (capacity - 1)
    # revisits are recognised: going back over the same ground replaces the old copies
    back = KeyframeBuffer(capacity=12, recent_window=2)
    path = list(range(40)) + list(range(39, -1, -1))
    for i, x in enumerate(path):
        back.add(make_frame(i, position=(float(x), 0.0, 0.0)))
    positions = [path[i] for i in back.frame_indices]
    assert len(set(positions)) >= len(positions) - 1  # at most one place held twice
    assert max(positions) >= 36 and min(positions) == 0


def test_sampling_frequencies_follow_the_recent_uniform_mixture():
    buf = KeyframeBuffer(capacity=20, recent_window=4, recent_prob=0.5)
    for i in range(20):
        buf.add(make_frame(i, position=(float(i), 0.0, 0.0)))
    n = 40000
    counts = np.bincount(buf.sample_positions(n, torch.Generator().manual_seed(0)).numpy(), minlength=20)
    freq = counts / n
    want = np.full(20, 0.5 / 20)
    want[-4:] += 0.5 / 4
    sigma = np.sqrt(want * (1 - want) / n)
    assert np.all(np.abs(freq - want) < 5 * sigma)
    assert counts.min() > 0  # every old keyframe keeps being replayed
    # recent_prob 0: uniform; 1: only the window
    buf.recent_prob = 1.0
    assert set(buf.sample_positions(500, torch.Generator().manual_seed(1)).tolist()) == {16, 17, 18, 19}


def test_sampling_is_deterministic_with_a_seeded_generator():
    buf = KeyframeBuffer(capacity=12, recent_window=3)
    for i in range(15):
        buf.add(make_frame(i, position=(float(i), 1.0, 0.0)))
    a = [f.index for f in buf.sample(64, torch.Generator().manual_seed(7))]
    b = [f.index for f in buf.sample(64, torch.Generator().manual_seed(7))]
    c = [f.index for f in buf.sample(64, torch.Generator().manual_seed(8))]
    assert a == b and a != c
    assert buf.sample(0, torch.Generator()) == []
    with pytest.raises(ValueError, match="empty"):
        KeyframeBuffer(capacity=2, recent_window=1).sample(1)


def test_frames_are_stored_as_cpu_copies_without_the_right_image():
    frame = make_frame(3, with_right=True)
    buf = KeyframeBuffer(capacity=4, recent_window=2)
    buf.add(frame)
    stored = buf[0]
    frame.rgb.zero_()
    assert stored.rgb.any() and stored.right is None and stored.rgb.device.type == "cpu"
    assert stored.rgb.is_pinned() == torch.cuda.is_available() == buf.pin_memory
    device = "cuda" if torch.cuda.is_available() else "cpu"
    moved = buf.sample(2, torch.Generator().manual_seed(0), device=device)
    assert all(f.depth.device.type == device and torch.equal(f.labels.cpu(), stored.labels) for f in moved)


def test_state_dict_round_trip_through_torch_save():
    buf = KeyframeBuffer(capacity=6, recent_window=2, recent_prob=0.3, rotation_weight=0.5)
    for i in range(11):
        buf.add(make_frame(i, position=(float(i % 4), float(i // 4), 0.0)))
    blob = io.BytesIO()
    torch.save(buf.state_dict(), blob)
    blob.seek(0)
    again = KeyframeBuffer(capacity=2, recent_window=1)
    again.load_state_dict(torch.load(blob, weights_only=True))
    assert (again.capacity, again.recent_window, again.recent_prob, again.rotation_weight) == (6, 2, 0.3, 0.5)
    assert again.frame_indices == buf.frame_indices and (again.num_added, again.num_evicted) == (11, 5)
    for a, b in zip(again, buf):
        assert all(torch.equal(getattr(a, k), getattr(b, k)) for k in ("rgb", "c2w", "K", "depth", "labels"))
    assert torch.equal(again.sample_positions(30, torch.Generator().manual_seed(3)),
                       buf.sample_positions(30, torch.Generator().manual_seed(3)))
    # both continue identically
    assert again.add(make_frame(11, position=(9.0, 9.0, 0.0))) == buf.add(make_frame(11, position=(9.0, 9.0, 0.0)))


def test_bad_configuration_and_frames_raise_naming_the_field():
    with pytest.raises(ValueError, match="capacity"):
        KeyframeBuffer(capacity=0)
    with pytest.raises(ValueError, match="recent_window"):
        KeyframeBuffer(capacity=4, recent_window=5)
    with pytest.raises(ValueError, match="recent_prob"):
        KeyframeBuffer(capacity=4, recent_window=2, recent_prob=1.5)
    buf = KeyframeBuffer(capacity=4, recent_window=2)
    with pytest.raises(TypeError, match="frame"):
        buf.add({"rgb": torch.zeros(H, W, 3)})
    bad = make_frame(1)
    bad.c2w = bad.c2w.clone()
    bad.c2w[0, 0] = 2.0
    with pytest.raises(ValueError, match="c2w"):
        buf.add(bad)
    with pytest.raises(ValueError, match="n"):
        buf.sample_positions(-1)
    assert len(buf) == 0


def test_sampling_while_another_thread_adds_frames():
    import threading

    buf = KeyframeBuffer(capacity=8, recent_window=2)
    buf.add(make_frame(0))
    errors, seen = [], set()

    def sampler():
        gen = torch.Generator().manual_seed(0)
        try:
            for _ in range(300):
                seen.update(f.index for f in buf.sample(4, gen))
        except Exception as err:  # noqa: BLE001 - reported by the assertion below
            errors.append(err)

    thread = threading.Thread(target=sampler)
    thread.start()
    for i in range(1, 80):
        buf.add(make_frame(i, position=(float(i), 0.0, 0.0)))
    thread.join()
    assert not errors and len(buf) == 8 and seen  # no sampler error while the buffer changed under it


class _View:
    """A stand-in prepared view: the frame's index and rgb, its nbytes those of the rgb."""

    def __init__(self, frame, calls):
        self.index, self.rgb = frame.index, frame.rgb.clone()
        self.nbytes = self.rgb.numel()
        calls.append(frame.index)


def test_prepared_views_stay_within_their_budget_and_follow_the_keyframes():
    calls = []
    per_view = H * W * 3
    buf = KeyframeBuffer(capacity=4, recent_window=1, prepare=lambda f: _View(f, calls), prepared_bytes=3 * per_view)
    for i in range(3):
        buf.add(make_frame(i, position=(float(i), 0.0, 0.0)))
    assert buf.num_views == 3 and buf.views_nbytes == 3 * per_view and calls == [0, 1, 2]
    buf.add(make_frame(3, position=(3.0, 0.0, 0.0)))  # over budget: not prepared (a kept view's size tells)
    assert buf.num_views == 3 and calls == [0, 1, 2]
    # the same draws as sample(); kept views come back as they are, the other one is prepared anew
    views = buf.sample_prepared(40, torch.Generator().manual_seed(1))
    frames = buf.sample(40, torch.Generator().manual_seed(1))
    assert [v.index for v in views] == [f.index for f in frames]
    assert all(torch.equal(v.rgb, f.rgb) for v, f in zip(views, frames))
    assert len(calls) == 3 + sum(f.index == 3 for f in frames)
    # an eviction drops the evicted view and frees room for the newest keyframe's
    dropped = buf.add(make_frame(4, position=(3.0, 0.0, 0.0)))
    assert dropped is not None and len(buf) == 4 and buf.num_views == 3
    kept = {v.index for v in buf.sample_prepared(60, torch.Generator().manual_seed(2))}
    assert dropped not in kept and 4 in kept
    # a load rebuilds the views (never saved), newest first, within the budget
    again = KeyframeBuffer(capacity=4, recent_window=1, prepare=lambda f: _View(f, calls), prepared_bytes=per_view)
    again.load_state_dict(buf.state_dict())
    assert again.num_views == 1 and again.frame_indices == buf.frame_indices
    with pytest.raises(ValueError, match="prepared_bytes"):
        KeyframeBuffer(capacity=4, recent_window=1, prepared_bytes=-1)
    with pytest.raises(ValueError, match="prepare"):
        KeyframeBuffer(capacity=4, recent_window=1).sample_prepared(1)
