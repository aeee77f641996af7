"""The teacher actor (inference side): an ELU MLP 512-256-128 over [state s_t ‖ reference s_ref].

The network is laid out exactly as rsl-rl's ``MLPModel`` actor (``obs_normalizer`` =
``EmpiricalNormalization`` over the concatenated 316-d input, then ``mlp`` = rsl-rl ``MLP``),
so a trained rsl-rl actor's ``state_dict`` (minus its action-noise parameters) loads as is.
PPO's Gaussian noise is a training-time thing: the inference output is the mean action.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any, ClassVar

import numpy as np
import torch
from rsl_rl.modules import MLP, EmpiricalNormalization
from torch import nn

from lwbc.errors import LwbcError
from lwbc.policies.contract import PolicyContract, check_keys, contract_of
from lwbc.sim.layout import NUM_ACTIONS, REFERENCE_LAYOUT, TEACHER_STATE_LAYOUT, size

TEACHER_HIDDEN: tuple[int, ...] = (512, 256, 128)


@dataclass(frozen=True)
class TeacherCfg:
    """Architecture of the teacher actor (stored as the checkpoint's ``arch``)."""

    state_dim: int = size(TEACHER_STATE_LAYOUT)
    """Robot state s_t size (175)."""
    reference_dim: int = size(REFERENCE_LAYOUT)
    """Reference s_ref size (141)."""
    num_actions: int = NUM_ACTIONS
    """Output size (27)."""
    hidden: tuple[int, ...] = TEACHER_HIDDEN
    """Hidden widths (the paper: 512-256-128)."""
    activation: str = "elu"
    """Activation between layers (an rsl-rl activation name)."""
    normalize_obs: bool = True
    """Apply the empirical observation normaliser (False: rsl-rl's ``obs_normalization=False``)."""

    def __post_init__(self) -> None:
        if min(self.state_dim, self.reference_dim, self.num_actions) < 1 or not self.hidden or min(self.hidden) < 1:
            raise LwbcError(f"teacher sizes must be positive and hidden non-empty: {asdict(self)}")

    @property
    def obs_dim(self) -> int:
        """Network input size."""
        return self.state_dim + self.reference_dim

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (tuples become lists)."""
        out = asdict(self)
        out["hidden"] = list(self.hidden)
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], source: str = "teacher arch") -> TeacherCfg:
        """Inverse of :meth:`to_dict`; unknown keys raise naming ``source`` and the valid keys."""
        kw = check_keys(cls, data, source)
        if "hidden" in kw:
            kw["hidden"] = tuple(int(x) for x in kw["hidden"])
        return cls(**kw)


def make_teacher_cfg(**overrides: Any) -> TeacherCfg:
    """The paper's teacher actor, optionally with fields replaced."""
    if "hidden" in overrides:
        overrides["hidden"] = tuple(overrides["hidden"])
    return TeacherCfg(**overrides)


def teacher_obs_slices(state_dim: int) -> dict[str, slice]:
    """Where ``teacher_state`` and ``reference`` sit in the task's flat teacher observation (the
    privileged state first): the one place that knows the order."""
    return {"teacher_state": slice(0, state_dim), "reference": slice(state_dim, None)}


def split_teacher_obs(obs: Any, state_dim: int) -> dict[str, Any]:
    """The flat teacher observation (N, state + reference), numpy or torch, split by name."""
    return {key: obs[..., part] for key, part in teacher_obs_slices(state_dim).items()}


class TeacherActor(nn.Module):
    """Deterministic teacher actor: raw actions (B, 27) from state (B, 175) and reference (B, 141)."""

    kind: ClassVar[str] = "teacher"

    def __init__(self, cfg: TeacherCfg) -> None:
        super().__init__()
        self.cfg = cfg
        self.obs_normalizer: nn.Module = EmpiricalNormalization(cfg.obs_dim) if cfg.normalize_obs else nn.Identity()
        self.mlp = MLP(cfg.obs_dim, cfg.num_actions, list(cfg.hidden), cfg.activation)

    def forward(self, teacher_state: torch.Tensor, reference: torch.Tensor) -> torch.Tensor:
        """Raw (mean) actions."""
        return self.mlp(self.obs_normalizer(torch.cat([teacher_state, reference], dim=-1)))


class TeacherPolicyBase:
    """Policy plumbing shared by the torch and ONNX teachers: reads ``teacher_state``, ``reference``
    and, for a residual teacher (contract ``action_offset`` = ``reference_joint_pos``), the
    reference joint angles of the next control step ``reference_joint_pos`` that its actions add to."""

    def __init__(self, meta: Mapping[str, Any]) -> None:
        self.meta = dict(meta)
        self.kind = "teacher"
        self.contract: PolicyContract = contract_of(meta)
        self._dims = {"teacher_state": int(meta["arch"]["state_dim"]), "reference": int(meta["arch"]["reference_dim"])}
        if self.contract.action_offset == "reference_joint_pos":
            self._dims["reference_joint_pos"] = len(self.contract.joint_names)
        self.input_keys: tuple[str, ...] = tuple(self._dims)

    def reset(self, world_ids: np.ndarray | list[int] | None = None) -> None:
        """The teacher is memoryless: nothing to reset."""

    def latent(self) -> np.ndarray | None:
        """The teacher has no latent."""
        return None

    def act(self, obs: Mapping[str, Any]) -> np.ndarray:
        """Joint PD targets (rad), float32 (N, 27)."""
        arrays = []
        for key, dim in self._dims.items():
            if key not in obs:
                raise LwbcError(f"teacher policy: observation {key!r} missing; given: {', '.join(obs)}")
            arr = np.asarray(obs[key], np.float32)
            if arr.ndim != 2 or arr.shape[1] != dim:
                raise LwbcError(f"teacher policy: {key!r} has shape {arr.shape}, expected (N, {dim})")
            arrays.append(arr)
        return self._infer(*arrays)

    def _infer(self, teacher_state: np.ndarray, reference: np.ndarray,
               reference_joint_pos: np.ndarray | None = None) -> np.ndarray:
        """Joint targets (N, 27)."""
        raise NotImplementedError


class TeacherPolicy(TeacherPolicyBase):
    """A torch teacher actor as a Policy."""

    def __init__(self, module: TeacherActor, meta: Mapping[str, Any]) -> None:
        super().__init__(meta)
        self.module = module.eval()

    @torch.inference_mode()
    def _infer(self, teacher_state: np.ndarray, reference: np.ndarray,
               reference_joint_pos: np.ndarray | None = None) -> np.ndarray:
        raw = self.module(torch.from_numpy(teacher_state), torch.from_numpy(reference))
        return self.contract.to_targets(raw.numpy(), reference_joint_pos)
