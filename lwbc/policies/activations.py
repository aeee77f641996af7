"""A faster ELU for CPU training, a drop-in for ``torch.nn.ELU`` (alpha 1).

rsl-rl's networks use ELU. On the x86 CPU builds of torch this project pins, ``F.elu`` goes
through a scalar ``expm1`` and costs more than the matrix products around it: at 1,024 x 512
activations on one thread 7.0 ms forward against 0.45 ms for ``exp`` alone, and in a teacher PPO
iteration the ELU forward passes took 1.5 s of 7.6 s (cProfile, ``lwbc bench train`` settings).

:class:`FastELU` computes the same function from vectorised kernels:
``elu(x) = (exp(min(x, 0)) - 1) + relu(x)``, whose derivative is ``exp(min(x, 0))`` everywhere
(at 0 both sides give 1, as for ELU with alpha 1). For ``x > 0`` the result is ``x`` exactly;
for ``x <= 0`` it differs from ``F.elu`` by at most one float32 rounding of ``exp`` (6e-8
measured). The saved ``exp`` term is the backward pass's whole work, so training also skips
ELU's separate backward kernel.

It is used where speed is spent (PPO updates and collection, DAgger); policy checkpoints keep
``torch.nn.ELU``, so evaluation and exports compute exactly what they did before.
"""

from __future__ import annotations

import torch
from torch import nn


class _ELUFunction(torch.autograd.Function):
    """ELU with alpha 1 whose backward reuses the forward's ``exp(min(x, 0))``."""

    @staticmethod
    def forward(ctx, x: torch.Tensor) -> torch.Tensor:  # type: ignore[override]
        negative_part = torch.exp(torch.clamp(x, max=0.0))
        ctx.save_for_backward(negative_part)
        return (negative_part - 1.0) + torch.relu(x)

    @staticmethod
    def backward(ctx, grad_out: torch.Tensor) -> torch.Tensor:  # type: ignore[override]
        (negative_part,) = ctx.saved_tensors
        return grad_out * negative_part


def fast_elu(x: torch.Tensor) -> torch.Tensor:
    """ELU (alpha 1) of ``x`` from vectorised kernels; differentiable."""
    if torch.is_grad_enabled() and x.requires_grad:
        return _ELUFunction.apply(x)
    return (torch.exp(torch.clamp(x, max=0.0)) - 1.0) + torch.relu(x)


class FastELU(nn.Module):
    """``torch.nn.ELU()`` computed by :func:`fast_elu` (no parameters, same state dict)."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """ELU of ``x``."""
        return fast_elu(x)


def use_fast_elu(module: nn.Module) -> int:
    """Replace every ``nn.ELU`` with alpha 1 inside ``module`` by :class:`FastELU`, in place;
    returns how many were replaced. Parameters and state dicts are unchanged (ELU has none), so
    checkpoints written before and after load into either."""
    replaced = 0
    # Not named_children(): it yields a module once however often it is registered, and rsl-rl's
    # MLP registers one activation instance between every pair of layers.
    for name, child in list(module._modules.items()):
        if child is None:
            continue
        if isinstance(child, nn.ELU) and child.alpha == 1.0 and not child.inplace:
            setattr(module, name, FastELU())
            replaced += 1
        else:
            replaced += use_fast_elu(child)
    return replaced
