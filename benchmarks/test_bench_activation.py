"""ELU forward + backward at a PPO mini-batch's size, torch's against lwbc's
(run: pytest benchmarks --benchmark-enable). The teacher's update runs 1,024-row batches (512
transitions and their mirrors) through 512-256-128 layers."""

from __future__ import annotations

import pytest
import torch
from rsl_rl.modules import MLP

from lwbc.policies.activations import use_fast_elu

pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.mark.parametrize("fast", [False, True], ids=["torch_elu", "fast_elu"])
def test_teacher_mlp_forward_backward(benchmark, fast: bool) -> None:
    """One actor-sized MLP forward and backward on a 1,024-row mini-batch."""
    torch.manual_seed(0)
    net = MLP(379, 27, [512, 256, 128], "elu")
    if fast:
        assert use_fast_elu(net) == 3
    x = torch.randn(1024, 379)

    def step() -> None:
        net.zero_grad(set_to_none=True)
        net(x).square().mean().backward()

    benchmark(step)
    assert all(p.grad is not None and torch.isfinite(p.grad).all() for p in net.parameters())
