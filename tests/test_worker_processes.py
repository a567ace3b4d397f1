"""Worker processes of a job (the demo's cells) do not outlive it: a job killed outright (``kill -9``,
out of memory) takes both a busy and an idle worker with it (``warpsplat.stages.exit_with_parent``)."""

from __future__ import annotations

import os
import subprocess
import sys
import time

SCRIPT = """
import multiprocessing, os, sys, time
from concurrent.futures import ProcessPoolExecutor

from warpsplat import stages


def start(parent):
    stages.PARENT_GONE_GRACE_S = 1.0  # what the test waits for, not the default
    stages.exit_with_parent(parent)


def task(seconds):
    stages.terminate_as_exit()  # as the demo's cells do: SIGTERM ends the task, the pool catches it
    time.sleep(seconds)
    return os.getpid()


if __name__ == "__main__":
    pool = ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("spawn"), initializer=start,
                               initargs=(os.getpid(),))
    quick, slow = pool.submit(task, 0.1), pool.submit(task, 600)
    idle = quick.result()  # this worker now waits for more work, the other one is busy
    while len(pool._processes) < 2:
        time.sleep(0.1)
    print(" ".join(str(p) for p in pool._processes), flush=True)
    os.kill(os.getpid(), 9)
"""


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    with open(f"/proc/{pid}/stat") as f:  # a zombie (exited, not yet reaped by init) counts as gone
        return f.read().split(")")[-1].split()[0] != "Z"


def test_a_job_killed_outright_takes_its_busy_and_idle_workers_with_it(tmp_path):
    script = tmp_path / "job.py"
    script.write_text(SCRIPT)
    out, err = tmp_path / "stdout", tmp_path / "stderr"
    with open(out, "w") as o, open(err, "w") as e:  # files, not pipes: the orphans would hold those open
        code = subprocess.run([sys.executable, str(script)], stdout=o, stderr=e, timeout=300).returncode
    assert code == -9, err.read_text()[-2000:]
    workers = [int(p) for p in out.read_text().split()]
    assert len(workers) == 2
    deadline = time.monotonic() + 30  # 1 s polls + 1 s grace, with room for a loaded machine
    while any(_alive(p) for p in workers) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not any(_alive(p) for p in workers), "a worker outlived its job"
