"""Several processes under torchrun on the CPU (gloo): data-parallel training equals one process with
the same global batch, and a rank that fails makes the launch fail with its error instead of hanging."""

import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest
import torch
from seg_helpers import tiny_model_kwargs

from warpsplat.checkpoint import load as load_checkpoint
from warpsplat.perception.segmentation.model import SegmentationModel
from warpsplat.perception.training import STATE_FILE, process_share

LAUNCH_TIMEOUT_S = 600  # a hang fails the test instead of stalling the suite (the load of a shared machine included)


def torchrun(args: list, tmp: Path, nproc: int = 2, timeout: float = LAUNCH_TIMEOUT_S) -> subprocess.CompletedProcess:
    """``torchrun --standalone --nproc-per-node nproc ARGS`` with one thread per process; its logs in ``tmp``
    (without ``--log-dir`` torchrun leaves a ``torchelastic_*`` folder in the system's temp folder each launch)."""
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    return subprocess.run([sys.executable, "-m", "torch.distributed.run", "--standalone",
                           f"--nproc-per-node={nproc}", f"--log-dir={tmp / 'torchrun-logs'}", *map(str, args)],
                          env=env, capture_output=True, text=True, timeout=timeout)


def test_process_share_splits_a_step_and_weights_it():
    frames = list(range(10))
    one = process_share(frames, 4, 0, 1)
    assert [p for p, _ in one] == [[0, 1, 2, 3], [4, 5, 6, 7], [8, 9]] and [w for _, w in one] == [0.4, 0.4, 0.2]
    two = [process_share(frames, 4, r, 2) for r in range(2)]
    assert [[p for p, _ in s] for s in two] == [[[0, 1, 2, 3], [4]], [[5, 6, 7, 8], [9]]]

    def frame_weights(shares, world):  # what each frame's loss weighs in the averaged gradient
        return {f: w / len(p) / world for s in shares for p, w in s for f in p}

    assert frame_weights([one], 1) == pytest.approx({f: 0.1 for f in frames})
    assert frame_weights(two, 2) == pytest.approx({f: 0.1 for f in frames})
    assert process_share([7], 4, 0, 2) == [([7], 2.0)]
    assert process_share([7], 4, 1, 2) == [([7], 0.0)]  # an empty share still runs (DDP), weighted 0


def _train_seg_args(dataset, out) -> list:
    kw = tiny_model_kwargs("manet")
    return ["train-seg", str(dataset), "--out", str(out), "--arch", "manet", "--encoder", kw["encoder"],
            "--decoder-channels", "16,16,8,8,8", "--epochs", "2", "--batch-size", "3", "--accumulation", "2",
            "--warmup-epochs", "0", "--lr", "1e-3", "--no-augment", "--no-test", "--device", "cpu", "--no-progress"]


@pytest.mark.slow
def test_two_processes_train_the_same_weights_as_one(tiny_spirals, tmp_path):
    """6 training frames, 2 micro-batches of 3 per optimiser step: one process accumulates both, two
    processes take one each; after two steps (an epoch each) the weights agree. Both run with one thread,
    so the sums inside each convolution are ordered alike (with other thread counts float rounding
    differs, and Adam's first steps turn the rounding of near-zero gradients into +-lr)."""
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    r = subprocess.run([sys.executable, "-m", "warpsplat", *_train_seg_args(tiny_spirals, tmp_path / "one")],
                       env=env, capture_output=True, text=True, timeout=LAUNCH_TIMEOUT_S)
    assert r.returncode == 0, r.stderr[-3000:]
    r = torchrun(["-m", "warpsplat", *_train_seg_args(tiny_spirals, tmp_path / "two")], tmp_path)
    assert r.returncode == 0, r.stderr[-3000:]
    assert r.stdout.count("epoch 2/2, complete") == 1  # rank 0 alone reports
    one, two = (load_checkpoint(tmp_path / d / STATE_FILE) for d in ("one", "two"))
    assert one["step"] == two["step"] == 2
    torch.manual_seed(0)  # the recipe's seed: the initial weights
    init = SegmentationModel(**tiny_model_kwargs("manet"))
    names = [n for n, _ in init.named_parameters()]
    init = init.state_dict()
    moved = max(float((one["model"][n] - init[n]).abs().max()) for n in names)
    worst = max(float((one["model"][n] - two["model"][n]).abs().max()) for n in names)
    assert moved > 1e-3, moved  # the weights did train
    assert worst < 1e-6, worst
    for i, m in one["optimizer"]["state"].items():  # Adam's first moment: the gradients' running mean
        torch.testing.assert_close(two["optimizer"]["state"][i]["exp_avg"], m["exp_avg"], rtol=1e-5,
                                   atol=1e-6 * float(m["exp_avg"].abs().max()))
    # the logged losses are over the whole step on both; BatchNorm running statistics are rank 0's (not compared)
    assert [h["train_loss"] for h in two["history"]] == pytest.approx([h["train_loss"] for h in one["history"]],
                                                                      rel=1e-6)
    assert (tmp_path / "two" / "card.json").is_file() and not list((tmp_path / "two").glob("*.tmp"))


def test_a_failing_rank_fails_the_launch(tmp_path):
    script = tmp_path / "fail.py"
    script.write_text("from warpsplat import distributed as d\n"
                      "d.init('cpu')\n"
                      "if d.rank() == 1:\n"
                      "    raise RuntimeError('rank 1 fails on purpose')\n"
                      "d.barrier()\n")
    left = set(Path(tempfile.gettempdir()).glob("torchelastic_*"))
    r = torchrun([script], tmp_path, timeout=120)
    assert r.returncode != 0
    assert "rank 1 fails on purpose" in r.stderr
    # the launch's logs went to the test's folder, none to the system's temp folder
    assert (tmp_path / "torchrun-logs").is_dir() and set(Path(tempfile.gettempdir()).glob("torchelastic_*")) == left



LEAVE_SCRIPT = """
import json, os, sys
from warpsplat import distributed

def native_threads():  # the process's threads by name, C++ ones included (gloo's: gloo_tcp_loop, pt_gloo_runloop)
    return sorted(open(f"/proc/self/task/{t}/comm").read().strip() for t in os.listdir("/proc/self/task"))

with distributed.session("cpu"):
    import timm  # noqa: F401  # imported inside the group, as the segmentation models are (timm imports torch._dynamo)
    distributed.barrier()
    rank, inside = distributed.rank(), native_threads()
with open(os.path.join(sys.argv[1], f"threads_{rank}.json"), "w") as f:  # a file each: their stdout interleaves
    json.dump({"inside": inside, "after": native_threads()}, f)
"""


@pytest.mark.skipif(not os.path.isdir("/proc/self/task"), reason="reads the process's threads from Linux's /proc")
def test_leaving_the_group_stops_its_threads(tmp_path):
    """After the session no gloo thread runs, even when a module that binds the group at import (timm
    through torch.distributed.nn.functional) came in inside it: a gloo thread left running into
    interpreter shutdown can abort the process (it did, once in CI, under the demo's torchrun)."""
    script = tmp_path / "leave.py"
    script.write_text(LEAVE_SCRIPT)
    r = torchrun([script, tmp_path], tmp_path)
    assert r.returncode == 0, r.stderr[-3000:]
    for rank in (0, 1):
        threads = json.loads((tmp_path / f"threads_{rank}.json").read_text())
        assert any("gloo" in t for t in threads["inside"]), threads  # the check sees the group's threads
        assert not any("gloo" in t for t in threads["after"]), threads


DEMO_SCRIPT = """
import sys
from warpsplat import distributed
from warpsplat.demo import demo_config, run_demo
if __name__ == "__main__":  # its worker processes (one per core without torchrun) import it again
    with distributed.session("cpu") as device:
        run_demo(sys.argv[1], preset="tiny", device=device, depth_sources=["gt"], holdout_every=2, mapped_every=2,
                 config=demo_config(iterations_per_frame=1, final_iterations=2), progress=False)
"""


def _scores(x):
    """The numbers of an ablation summary without what differs by nature: times, speeds, paths, process
    (of the figures' paths, their file names)."""
    if isinstance(x, dict) and "top_down" in x:
        return {k: os.path.basename(v) for k, v in x.items()}
    if isinstance(x, dict):
        return {k: _scores(v) for k, v in x.items() if not any(w in k for w in ("second", "fps", "timings"))
                and k not in ("run", "dataset", "run_dir", "rank", "worker_pid", "device", "launch")}
    if isinstance(x, list):
        return [_scores(v) for v in x]
    return x


def _tables(report: str) -> list:
    """Every Markdown table of a report, without its columns of times, speeds and processes."""
    tables, rows = [], []
    for line in report.splitlines() + [""]:
        if line.startswith("|"):
            rows.append([c.strip() for c in line.strip("|").split("|")])
        elif rows:
            keep = [i for i, h in enumerate(rows[0]) if not any(w in h for w in ("/s", "FPS", "[s]", "Process"))]
            tables.append([[r[i] for i in keep if i < len(r)] for r in rows])
            rows = []
    return tables


@pytest.mark.slow
def test_demo_cells_split_over_two_processes_give_the_same_report(tmp_path):
    from warpsplat.demo import DATASET_FOLDER
    from warpsplat.sim.simulate import simulate

    script = tmp_path / "demo.py"
    script.write_text(DEMO_SCRIPT)
    data = simulate("tiny", tmp_path / "data", seed=0, progress=False, device="cpu")
    one, two = tmp_path / "one", tmp_path / "two"
    for out in (one, two):
        shutil.copytree(data, out / DATASET_FOLDER)
    r = subprocess.run([sys.executable, str(script), str(one)], capture_output=True, text=True,
                       timeout=LAUNCH_TIMEOUT_S, env={**os.environ, "OMP_NUM_THREADS": "1"})
    assert r.returncode == 0, r.stderr[-3000:]
    r = torchrun([script, two], tmp_path)
    assert r.returncode == 0, r.stderr[-3000:]
    a, b = (json.loads((d / "ablation.json").read_text()) for d in (one, two))
    cells = [e for e in b["cells"] if e["available"]]
    assert len(cells) >= 2 and [e["rank"] for e in cells] == [i % 2 for i in range(len(cells))]  # i, i + N, ...
    assert b["launch"]["processes"] == 2 and b["launch"]["devices"] == ["cpu", "cpu"] and a["launch"]["processes"] == 1
    assert all(e["wall_seconds"] > 0 for e in cells)
    assert _scores(a) == _scores(b)
    ra, rb = ((d / "report.md").read_text() for d in (one, two))
    scored = [t for t in _tables(ra) if t[0][0] != "stage"]  # the stage table is all times
    assert len(scored) >= 5 and scored == [t for t in _tables(rb) if t[0][0] != "stage"]
    assert "torchrun, 2 processes" in rb and "Process (device)" in rb
