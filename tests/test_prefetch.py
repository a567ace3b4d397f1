"""The front-end's prefetch (warpsplat.mapping.prefetch): frames in order, what the sequential
perception gives, at most ``ahead`` frames in advance, damaged frames and source errors handed over
at their turn with the frame named, the thread stopped on close; and a mapping run of the tiny
traverse with SGBM depth gives the same checkpoint with prefetch as without."""

from __future__ import annotations

import sys
import threading
import time

import pytest
import torch

from warpsplat.checkpoint import load as load_checkpoint
from warpsplat.dataset import DatasetError
from warpsplat.mapping.config import MapperConfig
from warpsplat.mapping.prefetch import perceived_frames
from warpsplat.mapping.run import CHECKPOINT, RunOptions, default_prefetch, run_mapping


class FakeDataset:
    """Frames are their index as a tensor; ``damaged`` indices raise DatasetError; reads are recorded."""

    def __init__(self, n, damaged=()):
        self.n, self.damaged, self.reads = n, set(damaged), []

    def __len__(self):
        return self.n

    def __getitem__(self, i):
        self.reads.append(i)
        if i in self.damaged:
            raise DatasetError(f"frame {i} is damaged", path=f"left/{i}.png")
        return torch.tensor(float(i))


def depth_of(frame):
    return frame * 2.0


def semantics_of(frame):
    return frame + 0.5


def thread_names():
    return {t.name for t in threading.enumerate()}


@pytest.mark.parametrize("ahead", [0, 1, 2, 4])
def test_frames_come_in_order_with_what_the_sequential_perception_gives(ahead):
    ds = FakeDataset(8, damaged={3})
    indices = [0, 1, 3, 4, 6, 7]
    got = list(perceived_frames(ds, indices, depth_of, semantics_of, ahead))
    assert [p.index for p in got] == indices
    for p in got:
        if p.index == 3:
            assert p.frame is None and p.depth is None and isinstance(p.error, DatasetError)
            assert str(p.error.path) == "left/3.png"
        else:
            assert p.error is None and p.frame.item() == p.index
            assert p.depth.item() == 2.0 * p.index and p.semantics.item() == p.index + 0.5
    assert "warpsplat-prefetch" not in thread_names()


def test_the_thread_stays_at_most_ahead_frames_in_advance():
    ds = FakeDataset(10)
    frames = perceived_frames(ds, range(10), depth_of, semantics_of, ahead=2)
    first = next(frames)
    time.sleep(0.5)  # time for the thread to run as far as its queue lets it
    # frame 0 handed over, frames 1 and 2 queued, frame 3 perceived and waiting for room: no further
    assert first.index == 0 and ds.reads == [0, 1, 2, 3]
    frames.close()
    assert "warpsplat-prefetch" not in thread_names()
    assert ds.reads == [0, 1, 2, 3]  # closing stops it after the frame it was on


def test_several_threads_perceive_side_by_side_within_the_bound():
    lock, active, most = threading.Lock(), [0], [0]

    def slow(frame):  # records how many calls run at once
        with lock:
            active[0] += 1
            most[0] = max(most[0], active[0])
        time.sleep(0.2)
        with lock:
            active[0] -= 1
        return frame * 2.0

    ds = FakeDataset(12)
    frames = perceived_frames(ds, range(12), slow, semantics_of, ahead=3)
    first = next(frames)
    time.sleep(1.0)  # time for the threads to run as far as the bound lets them
    assert first.index == 0 and sorted(ds.reads) == [0, 1, 2, 3, 4]  # at most ahead + 1 past the held frame
    assert most[0] == 3  # three frames perceived at once
    rest = list(frames)
    assert [p.index for p in rest] == list(range(1, 12)) and all(p.depth.item() == 2.0 * p.index for p in rest)
    assert "warpsplat-prefetch" not in thread_names()


def test_a_source_error_is_raised_at_its_frame_naming_it_after_the_frames_before():
    def failing(frame):
        if frame.item() == 4:
            raise ValueError("frame 4: no right image")
        return frame

    for ahead in (1, 3):  # one thread, or several (frames after the failing one may be done already)
        frames = perceived_frames(FakeDataset(8), range(8), failing, semantics_of, ahead=ahead)
        assert [next(frames).index for _ in range(4)] == [0, 1, 2, 3]
        with pytest.raises(ValueError, match="no right image") as err:
            next(frames)
        if sys.version_info >= (3, 11):  # exception notes (add_note) are Python 3.11's
            assert any("frame 4" in note and "ahead" in note for note in err.value.__notes__)
        assert "warpsplat-prefetch" not in thread_names()


def test_bad_prefetch_counts_are_refused():
    for bad in (-1, 1.5, True):
        with pytest.raises(ValueError, match="prefetch"):
            perceived_frames(FakeDataset(2), [0, 1], depth_of, semantics_of, bad)


def _assert_same_state(a, b, where="state"):
    """Every tensor equal (NaN where NaN) and every other value equal, times in seconds aside."""
    if isinstance(a, dict):
        assert set(a) == set(b), where
        for k in a:
            if k not in ("timings", "seconds") and not str(k).endswith("_s"):
                _assert_same_state(a[k], b[k], f"{where}[{k!r}]")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), where
        for k, (x, y) in enumerate(zip(a, b)):
            _assert_same_state(x, y, f"{where}[{k}]")
    elif isinstance(a, torch.Tensor):
        assert isinstance(b, torch.Tensor) and a.dtype == b.dtype and a.shape == b.shape, where
        assert torch.equal(torch.nan_to_num(a), torch.nan_to_num(b)) and torch.equal(a.isnan(), b.isnan()), where
    elif isinstance(a, float) and a != a:
        assert b != b, where
    else:
        assert a == b, where


def test_a_run_with_prefetch_maps_what_the_sequential_run_maps(tmp_path, tiny_traverse, monkeypatch):
    import warpsplat.mapping.run as run_module

    threads = []  # where each frame's SGBM ran

    def recording(name, **options):
        estimator = make_depth_estimator(name, **options)

        def depth(frame):
            threads.append(threading.current_thread().name)
            return estimator(frame)
        depth.needs = estimator.needs
        return depth

    make_depth_estimator = run_module.make_depth_estimator
    monkeypatch.setattr(run_module, "make_depth_estimator", recording)
    config = MapperConfig(voxel_size=0.5, iterations_per_frame=3, final_iterations=2)
    states = []
    for prefetch in (0, 1, 3):
        threads.clear()
        run = tmp_path / f"prefetch{prefetch}"
        opts = RunOptions(depth_source="sgbm", progress=False, config=config, max_frames=4, prefetch=prefetch)
        summary = run_mapping(tiny_traverse, run, opts)
        assert summary["frames_mapped"] == 4 and summary["gaussians"] > 0
        states.append(load_checkpoint(run / CHECKPOINT))
        assert threads == ["warpsplat-prefetch" if prefetch else "MainThread"] * 4
    assert default_prefetch("cuda:0") == 1 and default_prefetch("cpu") == 0  # on a GPU by default: it changes nothing
    assert default_prefetch("cpu", 2) == 2
    _assert_same_state(states[0], states[1])
    _assert_same_state(states[0], states[2])  # three frames' SGBM side by side, each thread its own matcher


def test_an_opencv_matcher_is_each_threads_own_and_a_copy_makes_its_own(tiny_traverse):
    import copy
    import pickle

    from warpsplat.dataset import TraverseDataset
    from warpsplat.perception.depth import make_depth_estimator

    sgbm, frame = make_depth_estimator("sgbm"), TraverseDataset(tiny_traverse)[0]
    want = sgbm(frame)
    got, matchers = {}, {}

    def work(name):
        got[name] = sgbm(frame)
        matchers[name] = sgbm._matcher(sgbm.num_disparities_for(float(frame.K[0, 0]), frame.baseline, frame.width))

    threads = [threading.Thread(target=work, args=(f"t{k}",)) for k in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert matchers["t0"] is not matchers["t1"]
    for depth in got.values():
        assert torch.equal(torch.nan_to_num(depth), torch.nan_to_num(want)) and torch.equal(depth.isnan(), want.isnan())
    for twin in (copy.deepcopy(sgbm), pickle.loads(pickle.dumps(sgbm))):
        assert torch.equal(torch.nan_to_num(twin(frame)), torch.nan_to_num(want))


def test_ctrl_c_while_waiting_for_a_frame_stops_the_thread_after_its_frame():
    import signal

    def slow(frame):
        time.sleep(1.0)
        return frame

    frames = perceived_frames(FakeDataset(5), range(5), slow, semantics_of, ahead=1)
    main = threading.main_thread().ident
    # Ctrl-C as in a terminal: a job started in the background by a shell inherits SIGINT ignored
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    timer = threading.Timer(0.2, signal.pthread_kill, (main, signal.SIGINT))  # Ctrl-C to this thread
    try:
        timer.start()
        t = time.perf_counter()
        with pytest.raises(KeyboardInterrupt):
            next(frames)  # frame 0 is 1 s away: the wait is interrupted, the thread stopped after that frame
        assert "warpsplat-prefetch" not in thread_names()
        assert time.perf_counter() - t < 1.9  # not the 5 s of every frame
    finally:
        timer.join()
        signal.signal(signal.SIGINT, previous)
        frames.close()


def test_the_prefetch_benchmark_runs_and_writes_its_ratio(tmp_path, tiny_traverse, capsys):
    import json

    from benchmark_scripts import load_script

    out = tmp_path / "bench_prefetch.json"
    assert load_script("bench_prefetch").main(["--dataset", str(tiny_traverse), "--max-frames", "2",
                                               "--repeats", "1", "--out", str(out)]) == 0
    result = json.loads(out.read_text())
    assert result["median_ratio"] > 0 and 0 < result["perception_share"] <= 1
    assert "ratio sequential / prefetch" in capsys.readouterr().out
