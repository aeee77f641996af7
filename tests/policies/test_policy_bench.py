"""``lwbc bench policy``: argument checks and the shape of one measurement."""

from __future__ import annotations

import pytest

from lwbc.errors import LwbcError
from lwbc.cli.bench import run_bench_policy
from lwbc.policies.bench import bench_student


def test_unknown_arch_lists_valid() -> None:
    """A wrong --arch names the valid archs before any timing starts."""
    with pytest.raises(LwbcError, match="unknown arch 'rnn'; valid: cvae, mlp"):
        run_bench_policy("rnn", "paper")


def test_too_few_steps_refused() -> None:
    """p99 needs at least 1000 timed steps to mean anything."""
    with pytest.raises(LwbcError, match="steps must be >= 1000"):
        run_bench_policy("cvae", "compact", steps=100)


def test_measurement_reports_step_and_forward_percentiles() -> None:
    """Each network gets positive, ordered p50/p99 for the control step and the full forward."""
    out = bench_student("cvae", "compact", steps=1000, warmup=20)
    assert 0 < out["p50_ms"] <= out["p99_ms"] and 0 < out["forward_p50_ms"] <= out["forward_p99_ms"]
    assert out["params"] == 1_522_459
