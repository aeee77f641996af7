"""Batch-1, one-thread inference latency of the students (run: pytest benchmarks --benchmark-enable).

``act`` is one 50 Hz control step as evaluation runs it (CVAE encoder only when the 10 Hz
history changes); ``forward`` is the whole network every step.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import torch

from lwbc.policies.bench import BENCH_TEXT, make_bench_student

CASES = [("cvae", "paper"), ("cvae", "compact"), ("mlp", "paper"), ("mlp", "compact")]

pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.mark.parametrize(("arch", "preset"), CASES)
def test_policy_act_step(benchmark, arch: str, preset: str) -> None:
    """One StudentPolicy.act control step with a cached text embedding."""
    policy, _ = make_bench_student(arch, preset, seed=0)
    proprio = np.random.default_rng(0).standard_normal((64, 1, 90)).astype(np.float32)
    frames = itertools.cycle(proprio)
    out = benchmark(lambda: policy.act({"proprio": next(frames), "text": BENCH_TEXT}))
    assert out.shape == (1, 27) and np.all(np.isfinite(out))


@pytest.mark.parametrize(("arch", "preset"), CASES)
def test_network_forward(benchmark, arch: str, preset: str) -> None:
    """The full network (encoder and decoder for the CVAE) in inference mode."""
    policy, encoder = make_bench_student(arch, preset, seed=0)
    history, obs = torch.randn(1, 20, 90), torch.randn(1, 90)
    text = torch.from_numpy(encoder.encode([BENCH_TEXT]))

    def forward() -> torch.Tensor:
        with torch.inference_mode():
            return policy.module(history, text, obs)

    assert benchmark(forward).shape == (1, 27)
