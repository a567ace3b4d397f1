"""`make test`'s browser step keeps apt's output out of the test log: it goes to a log file, and the
step prints one line (apt-get and id are stand-ins here: nothing is installed)."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _stand_in(folder: Path, name: str, script: str) -> None:
    path = folder / name
    path.write_text(f"#!/bin/sh\n{script}\n")
    path.chmod(0o755)


@pytest.mark.parametrize("apt_code, said", [(0, "done"), (100, "failed: the browser test will be skipped")])
def test_the_browser_step_logs_apt_and_prints_one_line(tmp_path, apt_code, said):
    bin_dir, log = tmp_path / "bin", tmp_path / "logs" / "apt.log"
    bin_dir.mkdir()
    _stand_in(bin_dir, "id", "echo 0")  # as root
    _stand_in(bin_dir, "apt-get", f'echo "Get:1 http://deb.debian.org $*"; echo "Setting up chromium"; exit {apt_code}')
    out = subprocess.run(["make", "-s", "-C", str(ROOT), "browser", f"CHROMIUM={tmp_path / 'no-chromium'}",
                          f"APT_LOG={log}"], capture_output=True, text=True, timeout=60,
                         env={**os.environ, "PATH": f"{bin_dir}:{os.environ['PATH']}"})
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert len(lines) == 1 and lines[0].endswith(f"(apt-get, output in {log}) ... {said}"), out.stdout
    assert "Get:1" not in out.stdout + out.stderr and "Get:1 http://deb.debian.org update -q" in log.read_text()
