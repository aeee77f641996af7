"""An evaluation interrupted by Ctrl-C and finished with --resume equals an uninterrupted one, byte for byte."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ARGS = ["eval", "smoke", "--policy", "cvae", "--policy", "test:reference"]


def _lwbc(args: list[str], **kw) -> subprocess.Popen:
    env = dict(os.environ, PYTHONHASHSEED="0")
    return subprocess.Popen([sys.executable, "-m", "lwbc.cli", *args], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, env=env, **kw)


def _sorted_csv(path: Path) -> list[str]:
    header, *rows = path.read_text().splitlines()
    return [header, *sorted(rows)]


@pytest.mark.slow
@pytest.mark.parametrize("interrupt_after_s", [6.0, 15.0])
def test_sigint_then_resume_gives_the_same_files(tmp_path, interrupt_after_s) -> None:
    """Interrupt after t seconds, resume: metrics.csv (as a set of rows) and summary.json's results
    equal the uninterrupted run's exactly."""
    full = _lwbc([*ARGS, "--out", str(tmp_path / "full")])
    assert full.wait(timeout=900) == 0, full.stderr.read().decode()[-2000:]
    cut = _lwbc([*ARGS, "--out", str(tmp_path / "cut")])
    time.sleep(interrupt_after_s)
    if cut.poll() is None:
        cut.send_signal(signal.SIGINT)
    cut.wait(timeout=300)
    resumed = _lwbc([*ARGS, "--out", str(tmp_path / "cut"), "--resume"])
    assert resumed.wait(timeout=900) == 0, resumed.stderr.read().decode()[-2000:]
    assert _sorted_csv(tmp_path / "cut" / "metrics.csv") == _sorted_csv(tmp_path / "full" / "metrics.csv")
    import json

    a, b = (json.loads((tmp_path / d / "summary.json").read_text()) for d in ("full", "cut"))
    for key in ("aggregates", "comparisons", "episodes_per_policy"):
        assert a.get(key) == b.get(key), key
