"""Retargeting throughput (pytest-benchmark; run with --benchmark-enable to time it)."""

from __future__ import annotations

import pytest

from lwbc.motion.builtin import builtin_motions
from lwbc.motion.retarget import G1Retargeter, RetargetResult
from lwbc.motion.retarget_problem import make_retarget_cfg


@pytest.fixture(scope="module")
def walk_and_retargeter() -> tuple:
    motion = next(m for m in builtin_motions() if m.name == "walk_forward")
    return motion, G1Retargeter(make_retarget_cfg())


def test_bench_retarget_walk(benchmark, walk_and_retargeter: tuple) -> None:
    """One 7 s walking clip, scaled, solved and checked; frames/s = frames / mean time."""
    motion, retargeter = walk_and_retargeter
    result: RetargetResult = benchmark(retargeter.retarget, motion)
    benchmark.extra_info["frames"] = result.stats["num_frames"]
    assert result.stats["joint_limit_violations"] == 0
    assert result.stats["mean_keypoint_err_m"] < 0.03
