"""The real command line in a subprocess, and checks that a refusal is one line, exit status 2, fast,
and changes no file (shared by the regression tests)."""

from __future__ import annotations

import hashlib
import os
import resource
import subprocess
import sys
import time
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

HANG_S = 120.0
"""Wall-clock limit of any one command: far above what it needs even on a loaded machine, so only a hang hits it."""
REFUSAL_CPU_S = 2.0
"""A refusal's CPU time (user + system, the process itself): the issue's "within 2 s", measured in
CPU time so that other work on the machine does not count (wall time on a shared 2-core machine does).
On a machine busy with other work even CPU time stretches (shared caches and cores), so the limit is
at least the CPU time of importing the scientific stack every refusal needs, measured here and now,
plus :data:`REFUSAL_WORK_CPU_S`: a refusal may not do more than that much work before it refuses."""
REFUSAL_WORK_CPU_S = 1.0
STACK_IMPORT = "import numpy, pandas, scipy.spatial, mujoco"


def measure_stack_import_cpu_s() -> float:
    """CPU seconds a fresh interpreter needs to import numpy, pandas, scipy.spatial and MuJoCo (best of 2)."""
    best = float("inf")
    for _ in range(2):
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        subprocess.run([sys.executable, "-c", STACK_IMPORT], check=True, capture_output=True, timeout=HANG_S)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        best = min(best, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime))
    return best


@lru_cache(maxsize=1)
def stack_import_cpu_s() -> float:
    """:func:`measure_stack_import_cpu_s`, measured once per session."""
    return measure_stack_import_cpu_s()


def refusal_limit_cpu_s(limit_s: float = REFUSAL_CPU_S) -> float:
    """The CPU limit of a refusal on this machine now (see :data:`REFUSAL_CPU_S`)."""
    return max(limit_s, stack_import_cpu_s() + REFUSAL_WORK_CPU_S)


@dataclass(frozen=True)
class Run:
    """One finished ``python -m lwbc`` process."""

    code: int
    out: str
    err: str
    cpu_s: float
    wall_s: float


def lwbc(*args: str | os.PathLike[str], cwd: Path, env: dict[str, str] | None = None) -> Run:
    """Run ``python -m lwbc ARGS`` in ``cwd`` and measure it (its CPU time from the children's rusage)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    env = {**os.environ, "LWBC_LOG_DIR": str(cwd / "logs"), **(env or {})}
    done = subprocess.run([sys.executable, "-m", "lwbc", *map(str, args)], check=False, cwd=cwd, capture_output=True,
                          text=True, timeout=HANG_S, env=env)
    wall_s = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu_s = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return Run(done.returncode, done.stdout, done.stderr, cpu_s, wall_s)


def assert_refused(run: Run, *fragments: str, cpu_limit_s: float | None = REFUSAL_CPU_S) -> None:
    """One ``lwbc: error:`` line holding every fragment, status 2, nothing on stdout, within the limit."""
    assert run.code == 2, (run.code, run.err[-2000:])
    assert run.err.count("\n") == 1 and run.err.startswith("lwbc: error: "), run.err[-2000:]
    assert "\x1b" not in run.err and "Traceback" not in run.err and run.out == ""
    for fragment in fragments:
        assert fragment in run.err, (fragment, run.err)
    if cpu_limit_s is not None:
        limit = refusal_limit_cpu_s(cpu_limit_s)
        if run.cpu_s >= limit:  # the machine may have got busier since the session's measurement: measure now
            limit = max(limit, measure_stack_import_cpu_s() + REFUSAL_WORK_CPU_S)
        assert run.cpu_s < limit, f"refused after {run.cpu_s:.2f} s of CPU (limit {limit:.2f} s): {run.err}"


def snapshot(*roots: Path) -> dict[str, str]:
    """Every file under ``roots`` (path -> SHA-256), to show a command changed nothing."""
    out = {}
    for root in roots:
        for path in sorted(root.rglob("*")):
            if path.is_file() and "logs" not in path.relative_to(root).parts:
                out[str(path)] = hashlib.sha256(path.read_bytes()).hexdigest()
            elif path.is_dir():
                out[str(path)] = "<dir>"
    return out
