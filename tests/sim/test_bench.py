"""``lwbc bench env`` and ``lwbc demo`` run and report what they promise."""

from __future__ import annotations

import json

import pytest

from lwbc.cli import main
from lwbc.errors import LwbcError
from lwbc.sim.bench import bench_env


def test_bench_env_json_has_the_documented_keys(capsys) -> None:
    """Users read the ratio and 2-thread scaling off one JSON object on the last stdout line."""
    assert main(["bench", "env", "--envs", "4", "--seconds", "0.2", "--threads", "2", "--json"]) == 0
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    for key in ("env_steps_per_s", "physics_steps_per_s", "ratio", "threads", "envs",
                "env_steps_per_s_1thread", "env_steps_per_s_2threads", "scaling_2threads",
                "threadpool_physics_steps_per_s", "batch_physics_steps_per_s"):
        assert key in result
    assert result["envs"] == 4 and result["threads"] == 2
    assert result["ratio"] == pytest.approx(result["env_steps_per_s"] / result["physics_steps_per_s"], rel=1e-3)
    assert result["scaling_2threads"] == pytest.approx(
        result["env_steps_per_s_2threads"] / result["env_steps_per_s_1thread"], rel=1e-3)
    assert 0.0 < result["ratio"] < 1.5


def test_bench_env_rejects_nonsense_arguments() -> None:
    """Zero worlds is one clear error, not a traceback."""
    with pytest.raises(LwbcError, match="--envs"):
        bench_env(envs=0, seconds=1.0)


def test_demo_prints_throughput(capsys) -> None:
    """The README's first command builds the G1 and prints env steps per second."""
    assert main(["demo", "--envs", "4", "--seconds", "0.3"]) == 0
    out = capsys.readouterr().out
    assert "env steps/s" in out and "pelvis height" in out
