"""The observation/action contract a policy carries, and the interface every policy offers.

The contract (:class:`PolicyContract`) is stored in every checkpoint (:mod:`lwbc.policies.checkpoint`)
and ONNX export; teacher, students and deployment read it from here.

Actions: every network outputs raw actions ``a``; the joint PD targets are
``offset + action_scale * a`` (:meth:`PolicyContract.to_targets`), where the offset is
``action_offset_rad`` (the home pose; students) or, when ``action_offset`` is
``"reference_joint_pos"`` (the tracking teacher), the reference joint angles of the next control
step, which the caller then passes as the ``reference_joint_pos`` input.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import MISSING, asdict, dataclass, fields
from functools import cached_property
from typing import Any, Protocol, TypeVar

import numpy as np

from lwbc.errors import LwbcError, choices_message
from lwbc.sim import layout

DEFAULT_ACTION_SCALE = 0.25
"""Raw-action-to-radian scale; a quarter radian per unit keeps an untrained policy near home."""


ACTION_OFFSETS: tuple[str, ...] = ("home", "reference_joint_pos")
"""What a contract's scaled raw action is added to."""


@dataclass(frozen=True)
class PolicyContract:
    """What a policy consumes and produces; identical for teacher and students of one robot."""

    joint_names: tuple[str, ...]
    """Actuated joints, in action order."""
    layouts: dict[str, tuple[tuple[str, int], ...]]
    """Observation layouts by name (proprio, teacher_state, privileged, reference): (block, size) pairs."""
    action_offset_rad: tuple[float, ...]
    """Added to the scaled raw action: the home pose."""
    action_scale: tuple[float, ...]
    """Per-joint raw-action scale (rad per unit)."""
    control_rate_hz: float = 50.0
    """Policy rate."""
    action_offset: str = "home"
    """What the scaled raw action is added to: ``home`` (``action_offset_rad``) or
    ``reference_joint_pos`` (the reference joint angles of the next step, an input of the policy)."""
    history_rate_hz: float = layout.STUDENT_HISTORY_RATE_HZ
    """Rate at which the students' proprio history is sampled."""
    history_steps: int = layout.STUDENT_HISTORY_STEPS
    """Length of the students' proprio history."""
    leg_natural_freq_hz: float = 30.0
    """Natural frequency of the leg PD loops the policy was trained with (the G1 model's gains,
    kp = armature * (2 pi f)^2; the upper body is always 10 Hz). Checkpoints written before this
    field existed were trained at 30 Hz."""

    def __post_init__(self) -> None:
        n = len(self.joint_names)
        if len(self.action_offset_rad) != n or len(self.action_scale) != n:
            raise LwbcError(f"contract: action offset ({len(self.action_offset_rad)}) and scale "
                            f"({len(self.action_scale)}) must have one entry per joint ({n})")
        if self.action_offset not in ACTION_OFFSETS:
            raise LwbcError(choices_message("contract action_offset", self.action_offset, ACTION_OFFSETS))
        if "proprio" not in self.layouts:
            raise LwbcError(f"contract: layouts must include 'proprio'; got {', '.join(self.layouts)}")
        stride = self.control_rate_hz / self.history_rate_hz
        if stride < 1 or abs(stride - round(stride)) > 1e-9:
            raise LwbcError(f"contract: history_rate_hz ({self.history_rate_hz}) must divide "
                            f"control_rate_hz ({self.control_rate_hz})")
        if self.history_steps < 1:
            raise LwbcError(f"contract: history_steps must be >= 1, got {self.history_steps}")

    @property
    def history_stride(self) -> int:
        """Control steps between two history samples (5 for 50 Hz / 10 Hz)."""
        return int(round(self.control_rate_hz / self.history_rate_hz))

    def size(self, layout_name: str) -> int:
        """Number of dims of a named observation layout."""
        if layout_name not in self.layouts:
            raise LwbcError(choices_message("observation layout", layout_name, tuple(self.layouts)))
        return sum(n for _, n in self.layouts[layout_name])

    @cached_property
    def _affine(self) -> tuple[np.ndarray, np.ndarray]:
        return np.asarray(self.action_offset_rad, np.float32), np.asarray(self.action_scale, np.float32)

    def to_targets(self, raw: np.ndarray, reference_joint_pos: np.ndarray | None = None) -> np.ndarray:
        """Joint PD targets (rad) from raw network actions ``(..., num_joints)``; a
        ``reference_joint_pos`` contract needs the reference angles of the next step."""
        offset, scale = self._affine
        if self.action_offset == "reference_joint_pos":
            if reference_joint_pos is None:
                raise LwbcError("this policy's actions are residuals on the reference joint angles: "
                                "pass reference_joint_pos (the reference angles of the next control step)")
            offset = np.asarray(reference_joint_pos, np.float32)
        return offset + scale * np.asarray(raw, np.float32)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        out = asdict(self)
        out["layouts"] = {k: [[b, n] for b, n in v] for k, v in self.layouts.items()}
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], source: str = "contract") -> PolicyContract:
        """Inverse of :meth:`to_dict`; unknown or missing keys raise naming ``source``."""
        kw = dict(check_keys(cls, data, source))
        kw["layouts"] = {k: tuple((str(b), int(n)) for b, n in v) for k, v in kw["layouts"].items()}
        for key in ("joint_names", "action_offset_rad", "action_scale"):
            kw[key] = tuple(kw[key])
        return cls(**kw)


def make_contract(num_dof: int = 27, action_scale: float | tuple[float, ...] = DEFAULT_ACTION_SCALE,
                  action_offset: str = "home", reference_layout: layout.Layout = layout.REFERENCE_LAYOUT,
                  leg_natural_freq_hz: float = 30.0) -> PolicyContract:
    """The G1 contract: canonical joints, the shared layouts, the action scale (one value for
    every joint, or one per joint), the action offset (``home``: the home pose;
    ``reference_joint_pos``: the tracking teacher's reference angles), the teacher's reference
    layout and the leg PD frequency."""
    from lwbc.robot.g1 import home_joint_pos, make_g1_cfg

    g1 = make_g1_cfg(num_dof)
    names = g1.actuated_joints
    if num_dof != layout.NUM_ACTIONS:
        raise LwbcError(f"the observation layouts are defined for {layout.NUM_ACTIONS} DoF, got num_dof={num_dof}")
    layouts = {"proprio": layout.PROPRIO_LAYOUT, "teacher_state": layout.TEACHER_STATE_LAYOUT,
               "privileged": layout.PRIVILEGED_LAYOUT, "reference": tuple(reference_layout)}
    scale = ((float(action_scale),) * len(names) if np.isscalar(action_scale)
             else tuple(float(x) for x in action_scale))  # type: ignore[union-attr]
    return PolicyContract(joint_names=names, layouts=layouts,
                          action_offset_rad=tuple(float(x) for x in home_joint_pos(names)),
                          action_scale=scale, control_rate_hz=g1.control_hz,
                          action_offset=action_offset, leg_natural_freq_hz=float(leg_natural_freq_hz))


C = TypeVar("C")


def check_keys(cls: type[C], data: Mapping[str, Any], source: str) -> dict[str, Any]:
    """``data`` as constructor kwargs of dataclass ``cls``; unknown / missing keys raise naming ``source``."""
    if not isinstance(data, Mapping):
        raise LwbcError(f"{source}: expected an object, got {type(data).__name__}")
    names = [f.name for f in fields(cls)]  # type: ignore[arg-type]
    unknown = sorted(set(data) - set(names))
    if unknown:
        raise LwbcError(f"{source}: unknown key(s) {', '.join(unknown)}; valid: {', '.join(names)}")
    required = [f.name for f in fields(cls)  # type: ignore[arg-type]
                if f.default is MISSING and f.default_factory is MISSING]
    missing = [k for k in required if k not in data]
    if missing:
        raise LwbcError(f"{source}: missing key(s) {', '.join(missing)}")
    return dict(data)


class Policy(Protocol):
    """What evaluation drives: teacher, students and ONNX files all look like this.

    ``obs`` maps names to per-world arrays with a leading world axis N: ``proprio`` (N, 90),
    ``teacher_state`` (N, 175), ``reference`` (N, 141), ``text_emb`` (N, D) or ``text`` (N
    strings, or one for all worlds), optionally ``history`` (N, 20, 90). Each policy reads the
    keys it needs (``input_keys``). ``act`` returns joint PD targets (rad), float32 (N, 27).
    """

    kind: str
    meta: dict[str, Any]
    contract: PolicyContract

    def reset(self, world_ids: np.ndarray | list[int] | None = None) -> None:
        """Forget the state (history, cached latent) of the given worlds (all when None)."""

    def act(self, obs: Mapping[str, Any]) -> np.ndarray:
        """Joint PD targets for every world."""

    def latent(self) -> np.ndarray | None:
        """The latent used at the last ``act`` (CVAE: mu, (N, latent)), or None."""


def contract_of(meta: Mapping[str, Any]) -> PolicyContract:
    """The contract stored in checkpoint metadata."""
    return PolicyContract.from_dict(meta["contract"], f"{meta.get('source', 'checkpoint')}: contract")


def _as_tuples(value: object) -> object:
    return tuple(_as_tuples(v) for v in value) if isinstance(value, (list, tuple)) else value


def check_contract(meta: Mapping[str, Any]) -> None:
    """Raise unless the checkpoint's observation/action contract is one this lwbc produces.

    Every loader that builds a runnable policy calls it (checkpoints, ONNX exports, the teacher a
    student distils), so a policy trained for another joint order, rate or observation layout is
    refused in one line instead of acting on misread observations."""
    source = meta.get("source", "checkpoint")
    got, want = contract_of(meta), make_contract()
    needed = ("teacher_state", "reference") if meta["kind"] == "teacher" else ("proprio",)
    checks: list[tuple[str, object, object]] = [("joint_names", got.joint_names, want.joint_names),
                                               ("control_rate_hz", got.control_rate_hz, want.control_rate_hz)]
    if meta["kind"] != "teacher":
        checks += [("history_rate_hz", got.history_rate_hz, want.history_rate_hz),
                   ("history_steps", got.history_steps, want.history_steps)]
    for k in needed:
        have = got.layouts.get(k)
        if k == "reference" and _as_tuples(have) in [_as_tuples(v) for v in layout.TEACHER_REFERENCE_LAYOUTS.values()]:
            continue  # either teacher observation set: the task builds the one the contract names
        checks.append((f"layouts.{k}", have, want.layouts[k]))
    for what, have, expected in checks:
        if _as_tuples(have) != _as_tuples(expected):
            raise LwbcError(f"{source}: observation contract does not match this lwbc: {what} is {have}, "
                            f"expected {expected} (the policy was trained for another observation layout)")


__all__ = ["DEFAULT_ACTION_SCALE", "ACTION_OFFSETS", "PolicyContract", "make_contract", "check_keys", "Policy",
           "contract_of", "check_contract"]
