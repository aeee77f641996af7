"""FastELU computes torch's ELU (values and gradients) and replaces every ELU of rsl-rl's networks."""

from __future__ import annotations

import torch
from rsl_rl.modules import MLP
from torch import nn

from lwbc.policies.activations import FastELU, fast_elu, use_fast_elu


def _probe() -> torch.Tensor:
    edges = torch.tensor([0.0, -0.0, 1e-30, -1e-30, 1e-8, -1e-8, 1e-3, -1e-3, 88.0, -88.0, -200.0, 200.0])
    return torch.cat([torch.randn(20_000, generator=torch.Generator().manual_seed(0)) * 4.0, edges])


def test_values_match_torch_elu_and_are_exact_above_zero() -> None:
    x = _probe()
    ours, torchs = fast_elu(x), nn.functional.elu(x)
    assert torch.equal(ours[x > 0], torchs[x > 0])
    assert (ours - torchs).abs().max().item() <= 1.2e-7
    assert torch.equal(fast_elu(torch.tensor([float("inf"), -float("inf")])), torch.tensor([float("inf"), -1.0]))


def test_gradients_match_torch_elu() -> None:
    x = _probe().requires_grad_()
    (nn.functional.elu(x) * torch.linspace(-1, 1, x.numel())).sum().backward()
    expected = x.grad.clone()
    x.grad = None
    (fast_elu(x) * torch.linspace(-1, 1, x.numel())).sum().backward()
    assert (x.grad - expected).abs().max().item() <= 1.2e-7
    double = torch.randn(64, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(fast_elu, (double,))


def test_every_elu_of_an_rsl_rl_mlp_is_replaced_and_outputs_keep() -> None:
    torch.manual_seed(0)
    net = MLP(40, 7, [64, 32, 16], "elu")
    state = {k: v.clone() for k, v in net.state_dict().items()}
    x = torch.randn(256, 40)
    before = net(x)
    replaced = use_fast_elu(net)
    assert replaced == 3  # one ELU instance registered after each hidden layer
    assert not any(isinstance(m, nn.ELU) for m in net.modules())
    assert sum(isinstance(m, FastELU) for m in net.modules()) >= 1
    assert (net(x) - before).abs().max().item() < 1e-5
    assert net.state_dict().keys() == state.keys()
    assert all(torch.equal(net.state_dict()[k], v) for k, v in state.items())


def test_other_activations_are_left_alone() -> None:
    net = nn.Sequential(nn.Linear(3, 3), nn.ELU(alpha=0.5), nn.Tanh(), nn.ELU(inplace=True))
    assert use_fast_elu(net) == 0
