"""Worker processes of a job (``warpsplat.workers.in_workers``: the demo's cells, the spirals' scenes)
end with it: a job killed outright (``kill -9``) takes its busy and its idle worker with it; Ctrl-C
ends the workers instead of letting them go on to the tasks queued for them; a worker that dies
ends the job with an error."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

from warpsplat.workers import WorkerDied, in_workers

PRELUDE = """
import os, signal, sys, time

from warpsplat import constants, workers


def task(seconds, log):
    constants.WORKER_STOP_GRACE_SECONDS = 1.0  # what the test waits for, not the default
    signal.signal(signal.SIGINT, signal.default_int_handler)  # as in a terminal (a background job ignores it)
    with open(log, "a") as f:
        f.write(f"{os.getpid()}\\n")
    time.sleep(seconds)
    return os.getpid()
"""

KILLED = PRELUDE + """
if __name__ == "__main__":
    results = workers.in_workers(task, [(0.1, sys.argv[1]), (600, sys.argv[1])], 2)
    next(results)  # one worker is busy with the second task, the other waits for work
    while len(open(sys.argv[1]).read().split()) < 2:
        time.sleep(0.1)
    import multiprocessing
    print(" ".join(str(p.pid) for p in multiprocessing.active_children()), flush=True)
    os.kill(os.getpid(), 9)
"""

CTRL_C = PRELUDE + """
if __name__ == "__main__":
    signal.signal(signal.SIGINT, signal.default_int_handler)
    results = workers.in_workers(task, [(600, sys.argv[1])] * 4, 2)
    try:
        while not os.path.exists(sys.argv[1]) or len(open(sys.argv[1]).read().split()) < 2:
            time.sleep(0.1)
        os.killpg(0, signal.SIGINT)  # Ctrl-C: the whole process group
        next(results)
    except KeyboardInterrupt:
        print("interrupted")
"""

HOLDING_A_LOCK = CTRL_C.replace("in_workers(task,", "in_workers(task_holding_a_lock,").replace(
    'if __name__ == "__main__":', """LOCKS = []


def task_holding_a_lock(seconds, log):
    import multiprocessing

    LOCKS.append(multiprocessing.Lock())  # kept for the process's life, as tqdm keeps the lock of its bars
    return task(seconds, log)


if __name__ == "__main__":""", 1)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
        with open(f"/proc/{pid}/stat") as f:  # a zombie (exited, not yet reaped by init) counts as gone
            return f.read().split(")")[-1].split()[0] != "Z"
    except (ProcessLookupError, FileNotFoundError):
        return False


def _run(tmp_path, script: str):
    """Run ``script`` in a session of its own; returns (exit code, stdout, pids of the tasks started)."""
    path, log, out = tmp_path / "job.py", tmp_path / "started", tmp_path / "stdout"
    path.write_text(script)
    with open(out, "w") as o, open(tmp_path / "stderr", "w") as e:  # files, not pipes: orphans would hold those
        code = subprocess.run([sys.executable, str(path), str(log)], stdout=o, stderr=e, timeout=300,
                              start_new_session=True).returncode
    return code, out.read_text(), [int(p) for p in log.read_text().split()]


def _gone(pids, seconds: float = 30.0) -> bool:
    deadline = time.monotonic() + seconds  # 1 s polls + 1 s grace, with room for a loaded machine
    while any(_alive(p) for p in pids) and time.monotonic() < deadline:
        time.sleep(0.2)
    return not any(_alive(p) for p in pids)


def test_a_job_killed_outright_takes_its_busy_and_idle_workers_with_it(tmp_path):
    code, out, started = _run(tmp_path, KILLED)
    assert code == -9, (tmp_path / "stderr").read_text()[-2000:]
    workers = [int(p) for p in out.split()]
    assert len(workers) == 2 and set(started) <= set(workers)
    assert _gone(workers), "a worker outlived its job"


def test_ctrl_c_ends_the_workers_before_the_tasks_queued_for_them(tmp_path):
    code, out, started = _run(tmp_path, CTRL_C)
    assert code == 0 and out.strip() == "interrupted", (tmp_path / "stderr").read_text()[-2000:]
    assert len(started) == 2  # tasks 3 and 4 never started
    assert _gone(started)


def test_ctrl_c_leaves_no_semaphore_of_a_worker_behind(tmp_path):
    # a worker ended by Ctrl-C unlinks the semaphores it made (else the resource tracker warns of them)
    code, out, started = _run(tmp_path, HOLDING_A_LOCK)
    err = (tmp_path / "stderr").read_text()
    assert code == 0 and out.strip() == "interrupted" and len(started) == 2, err[-2000:]
    assert "leaked semaphore" not in err, err[-2000:]


def _die(code):
    os._exit(code)


def test_a_worker_that_dies_ends_the_job_with_an_error_that_names_its_exit_code():
    with pytest.raises(WorkerDied, match=r"exit code 3\b.*--workers 1"):
        list(in_workers(_die, [(3,)], 1))
    with pytest.raises(KeyboardInterrupt):  # one ended by Ctrl-C: the job is interrupted, not failed
        list(in_workers(_die, [(128 + signal.SIGINT,)], 1))
