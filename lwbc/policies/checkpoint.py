"""Self-describing policy checkpoints and the observation/action contract they carry.

A checkpoint is a ``torch.save`` of a dict holding only tensors and one JSON string::

    {"lwbc_meta_json": "<json>", "state_dict": {name: tensor, ...}}

so ``torch.load(weights_only=True)`` reads it and nothing is unpickled. The metadata holds
everything needed to rebuild and drive the network without any training code:

- ``format_version`` (:data:`FORMAT_VERSION`), ``kind`` (teacher / cvae / mlp), ``created_by``;
- ``arch``: the network config (widths, latent size, preset, input sizes), see
  :mod:`lwbc.policies.students` and :mod:`lwbc.policies.teacher`;
- ``contract``: actuated joint names in order, observation layouts (block names and sizes),
  control rate, history rate and length, action offset (home pose) and scale;
- ``text_encoder``: ``{"id", "dim"}`` for students, ``null`` for the teacher;
- ``train_config``: the training configuration dict (free-form JSON).

Actions: every network outputs raw actions ``a``; the joint PD targets are
``offset + action_scale * a`` (:meth:`PolicyContract.to_targets`), where the offset is
``action_offset_rad`` (the home pose; students) or, when ``action_offset`` is
``"reference_joint_pos"`` (the tracking teacher), the reference joint angles of the next control
step, which the caller then passes as the ``reference_joint_pos`` input.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from dataclasses import MISSING, asdict, dataclass, fields
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol, TypeVar

import numpy as np

import lwbc
from lwbc.errors import LwbcError, choices_message, short_reason
from lwbc.sim import layout as L

if TYPE_CHECKING:
    import torch

    from lwbc.text.encoders import TextEncoder

FORMAT_VERSION = 1
KINDS: tuple[str, ...] = ("teacher", "cvae", "mlp")
SHIPPED_DIR = Path(__file__).resolve().parent.parent / "assets" / "checkpoints"
META_KEY = "lwbc_meta_json"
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
    history_rate_hz: float = L.STUDENT_HISTORY_RATE_HZ
    """Rate at which the students' proprio history is sampled."""
    history_steps: int = L.STUDENT_HISTORY_STEPS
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
                  action_offset: str = "home", reference_layout: L.Layout = L.REFERENCE_LAYOUT,
                  leg_natural_freq_hz: float = 30.0) -> PolicyContract:
    """The G1 contract: canonical joints, the shared layouts, the action scale (one value for
    every joint, or one per joint), the action offset (``home``: the home pose;
    ``reference_joint_pos``: the tracking teacher's reference angles), the teacher's reference
    layout and the leg PD frequency."""
    from lwbc.robot.g1 import home_joint_pos, make_g1_cfg

    g1 = make_g1_cfg(num_dof)
    names = g1.actuated_joints
    if num_dof != L.NUM_ACTIONS:
        raise LwbcError(f"the observation layouts are defined for {L.NUM_ACTIONS} DoF, got num_dof={num_dof}")
    layouts = {"proprio": L.PROPRIO_LAYOUT, "teacher_state": L.TEACHER_STATE_LAYOUT,
               "privileged": L.PRIVILEGED_LAYOUT, "reference": tuple(reference_layout)}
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


def make_meta(kind: str, arch: Mapping[str, Any], contract: PolicyContract,
              text_encoder: Mapping[str, Any] | TextEncoder | None = None,
              train_config: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Checkpoint metadata for a network of ``kind`` with config dict ``arch``."""
    if kind not in KINDS:
        raise LwbcError(choices_message("policy kind", kind, KINDS))
    if text_encoder is not None and not isinstance(text_encoder, Mapping):
        text_encoder = text_encoder.describe()
    if kind == "teacher" and text_encoder is not None:
        raise LwbcError("a teacher checkpoint takes no text encoder")
    if kind != "teacher":
        if text_encoder is None:
            raise LwbcError(f"a {kind} checkpoint needs the text encoder's id and dim")
        if int(text_encoder["dim"]) != int(arch["text_dim"]):
            raise LwbcError(f"text encoder {text_encoder['id']!r} is {text_encoder['dim']}-d but the "
                            f"{kind} network takes {arch['text_dim']}-d embeddings")
    return {
        "format_version": FORMAT_VERSION,
        "kind": kind,
        "created_by": f"lwbc {lwbc.__version__}",
        "arch": dict(arch),
        "contract": contract.to_dict(),
        "text_encoder": None if text_encoder is None else {"id": str(text_encoder["id"]),
                                                           "dim": int(text_encoder["dim"])},
        "train_config": dict(train_config or {}),
    }


def save_checkpoint(path: str | os.PathLike[str], module: torch.nn.Module, meta: Mapping[str, Any]) -> Path:
    """Write ``module``'s tensors and ``meta`` (from :func:`make_meta`); the arch must match the module."""
    import torch

    module_arch = module.cfg.to_dict()  # type: ignore[operator,union-attr]
    if meta.get("kind") != getattr(module, "kind", None) or dict(meta.get("arch", {})) != module_arch:
        raise LwbcError(f"checkpoint metadata (kind {meta.get('kind')!r}) does not describe the module "
                        f"(kind {getattr(module, 'kind', None)!r}, arch {module_arch})")
    text = json.dumps(dict(meta), sort_keys=True)
    state = {k: v.detach().cpu().contiguous() for k, v in module.state_dict().items()}
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.save({META_KEY: text, "state_dict": state}, path)
    return path


def shipped_names() -> list[str]:
    """Names of the checkpoints shipped in ``lwbc/assets/checkpoints`` (may be empty)."""
    return sorted(p.stem for p in SHIPPED_DIR.glob("*.pt")) if SHIPPED_DIR.is_dir() else []


def resolve_checkpoint(path_or_name: str | os.PathLike[str]) -> Path:
    """A file path, or a shipped name (teacher / cvae / mlp) mapped to its asset file."""
    path = Path(path_or_name)
    if path.exists():
        return path
    if str(path_or_name) in KINDS:
        shipped = SHIPPED_DIR / f"{path_or_name}.pt"
        if shipped.is_file():
            return shipped
        found = shipped_names()
        raise LwbcError(f"no shipped checkpoint {str(path_or_name)!r} in {SHIPPED_DIR}; shipped: "
                        f"{', '.join(found) if found else 'none yet'} (pass a checkpoint file path instead)")
    raise LwbcError(f"{path}: checkpoint file not found (or use a shipped name: {', '.join(KINDS)})")


def read_checkpoint(path_or_name: str | os.PathLike[str]) -> tuple[dict[str, Any], dict[str, torch.Tensor]]:
    """``(meta, state_dict)`` of a checkpoint file; ``meta["source"]`` is the file it came from."""
    import torch

    path = resolve_checkpoint(path_or_name)
    try:
        blob = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # weights_only unpickling of arbitrary bytes raises many kinds (IndexError, ...)
        raise LwbcError(f"{path}: not an lwbc checkpoint (torch could not read it: {short_reason(err)})") from err
    if not isinstance(blob, dict) or META_KEY not in blob or "state_dict" not in blob:
        raise LwbcError(f"{path}: not an lwbc checkpoint (no {META_KEY!r} / 'state_dict' entries)")
    try:
        meta = json.loads(blob[META_KEY])
    except (TypeError, json.JSONDecodeError) as err:
        raise LwbcError(f"{path}: checkpoint metadata is not valid JSON ({err})") from err
    version = meta.get("format_version")
    if version != FORMAT_VERSION:
        raise LwbcError(f"{path}: checkpoint format version {version!r} (written by "
                        f"{meta.get('created_by', 'unknown')}) cannot be read by lwbc {lwbc.__version__}, "
                        f"which reads format version {FORMAT_VERSION}")
    if meta.get("kind") not in KINDS:
        raise LwbcError(f"{path}: " + choices_message("policy kind", meta.get("kind"), KINDS))
    meta["source"] = str(path)
    return meta, blob["state_dict"]


def build_module(meta: Mapping[str, Any], state_dict: Mapping[str, torch.Tensor] | None = None) -> torch.nn.Module:
    """Rebuild the network described by ``meta`` (and load ``state_dict`` strictly), in eval mode."""
    from lwbc.policies.students import CvaeStudent, MlpStudent, StudentCfg
    from lwbc.policies.teacher import TeacherActor, TeacherCfg

    source = f"{meta.get('source', 'checkpoint')}: arch"
    module: torch.nn.Module
    if meta["kind"] == "teacher":
        module = TeacherActor(TeacherCfg.from_dict(meta["arch"], source))
    else:
        cfg = StudentCfg.from_dict(meta["arch"], source)
        if cfg.arch != meta["kind"]:
            raise LwbcError(f"{source}: arch {cfg.arch!r} does not match kind {meta['kind']!r}")
        module = CvaeStudent(cfg) if cfg.arch == "cvae" else MlpStudent(cfg)
    if state_dict is not None:
        try:
            module.load_state_dict(state_dict, strict=True)
        except RuntimeError as err:
            raise LwbcError(f"{meta.get('source', 'checkpoint')}: weights do not fit the described "
                            f"network ({str(err).splitlines()[0][:300]})") from err
    return module.eval()


def load_policy(path_or_name: str | os.PathLike[str], encoder: TextEncoder | None = None) -> Policy:
    """Load a checkpoint (or a shipped name, or an ``.onnx`` export) as a :class:`Policy`.

    ``encoder`` (students only) lets ``act`` take ``obs["text"]``; it must match the checkpoint.
    """
    if str(path_or_name).endswith(".onnx"):
        from lwbc.policies.export import load_onnx_policy

        return load_onnx_policy(path_or_name, encoder=encoder)
    meta, state = read_checkpoint(path_or_name)
    module = build_module(meta, state)
    if meta["kind"] == "teacher":
        from lwbc.policies.teacher import TeacherPolicy

        if encoder is not None:
            raise LwbcError(f"{meta['source']}: the teacher takes no text encoder")
        return TeacherPolicy(module, meta)
    from lwbc.policies.students import StudentPolicy

    return StudentPolicy(module, meta, encoder=encoder)


def contract_of(meta: Mapping[str, Any]) -> PolicyContract:
    """The contract stored in checkpoint metadata."""
    return PolicyContract.from_dict(meta["contract"], f"{meta.get('source', 'checkpoint')}: contract")


__all__ = [
    "FORMAT_VERSION", "KINDS", "SHIPPED_DIR", "DEFAULT_ACTION_SCALE", "PolicyContract", "make_contract",
    "Policy", "make_meta", "save_checkpoint", "read_checkpoint", "build_module", "load_policy",
    "resolve_checkpoint", "shipped_names", "contract_of", "check_keys",
]
