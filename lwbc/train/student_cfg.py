"""The DAgger student's training configuration and its JSON form (stored in every training state
and in the exported checkpoint's ``train_config``)."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from typing import Any

from lwbc.errors import LwbcError, choices_message
from lwbc.policies.students import (
    PRESET_NAMES,
    STUDENT_ARCHS,
)
from lwbc.tasks.tracking import TaskCfg, make_task_cfg
from lwbc.train.buffer import DEFAULT_MAX_BYTES

TRAIN_STATE_VERSION = 2
READABLE_TRAIN_STATE_VERSIONS = (1, 2)
"""Version 2 stores the per-iteration log compressed (:func:`lwbc.train.states.pack_history`);
version-1 states (plain JSON log) still load and resume."""


TRAIN_STATE_FORMAT = "lwbc-student-train"


@dataclass(frozen=True)
class StudentTrainCfg:
    """DAgger settings (defaults sized for a CPU; the paper's values are noted)."""

    task: TaskCfg = field(default_factory=make_task_cfg)
    arch: str = "cvae"
    preset: str = "compact"
    steps_per_iteration: int = 24
    """Control steps per world collected per iteration."""
    buffer_capacity: int = 16384
    """Rows of the FIFO buffer (paper: 1024 x 512)."""
    max_buffer_bytes: int = DEFAULT_MAX_BYTES
    batch_size: int = 1024
    """Rows per gradient step (paper: 1024 x 64)."""
    learning_rate: float = 3e-4
    """Adam step size (paper: 1e-5 at its 64x larger batches)."""
    epochs_per_iteration: int = 1
    updates_per_iteration: int = 0
    """When > 0, this many gradient steps per iteration on batches drawn at random from the whole
    buffer, instead of ``epochs_per_iteration`` passes over it: a large buffer (more diverse data)
    then costs no more learning time per iteration."""
    lambda_kl: float = 1e-3
    """Weight of the KL term (CVAE only)."""
    max_grad_norm: float = 1.0
    text_normalization: bool = True
    """Standardise the text embedding inside the student (``StudentCfg.text_normalization``); students
    shipped before it existed were trained without (``--no-text-normalization``)."""
    relative_tracking: bool = True
    relative_window_s: float = 1.0
    """The paper's dt of the relative-tracking objective."""
    relative_every_step: bool = True
    beta_start: float = 0.0
    """Probability that the teacher acts, at iteration 0 (0: student only, as in the paper)."""
    beta_iterations: int = 0
    """Iterations over which beta decays linearly to 0."""
    save_interval: int = 25
    keep_checkpoints: int = 2
    torch_threads: int = 1
    """Threads for torch (0: every core). One by default: the per-step student and teacher passes
    are tiny, and on the shared 2-core machine (simulator threads, other jobs) a second torch
    thread made a 64-world iteration about 5x slower, not faster."""

    def __post_init__(self) -> None:
        if self.arch not in STUDENT_ARCHS:
            raise LwbcError(choices_message("student arch", self.arch, STUDENT_ARCHS))
        if self.preset not in PRESET_NAMES:
            raise LwbcError(choices_message("width preset", self.preset, PRESET_NAMES))
        if self.updates_per_iteration < 0:
            raise LwbcError(f"updates_per_iteration must be >= 0, got {self.updates_per_iteration}")
        for name in ("steps_per_iteration", "buffer_capacity", "batch_size", "epochs_per_iteration",
                     "save_interval", "keep_checkpoints"):
            if getattr(self, name) < 1:
                raise LwbcError(f"{name} must be at least 1, got {getattr(self, name)}")
        if self.learning_rate <= 0 or self.lambda_kl < 0 or self.relative_window_s <= 0:
            raise LwbcError("learning_rate and relative_window_s must be positive and lambda_kl non-negative")
        if not 0.0 <= self.beta_start <= 1.0 or (self.beta_start > 0 and self.beta_iterations < 1):
            raise LwbcError(f"beta_start must be in [0, 1] (got {self.beta_start}) and, when positive, "
                            f"needs beta_iterations >= 1 (got {self.beta_iterations})")


def make_student_train_cfg(arch: str = "cvae", preset: str = "compact", num_envs: int = 64, seed: int = 0,
                           randomize: bool = True, action_scale_rad: float = 0.25,
                           teacher_task: dict[str, Any] | None = None, **overrides: Any) -> StudentTrainCfg:
    """DAgger configuration; ``action_scale_rad`` must be the teacher's residual scale, and
    ``teacher_task`` the task settings its contract fixes (``task_overrides_for_contract``)."""
    task = make_task_cfg(num_envs=num_envs, seed=seed, randomize=randomize, action_scale_rad=action_scale_rad,
                         **(teacher_task or {}))
    return StudentTrainCfg(task=task, arch=arch, preset=preset, **overrides)


def cfg_to_json(cfg: StudentTrainCfg) -> dict[str, Any]:
    """JSON-ready view of the configuration (stored in checkpoints, compared on resume)."""
    d = asdict(cfg)
    d["task"]["randomization"]["terms"] = sorted(d["task"]["randomization"]["terms"])
    return json.loads(json.dumps(d, default=list))
