"""Policies as evaluation sees them: one interface over teacher, CVAE, MLP, ONNX and test policies.

An :class:`EvalPolicy` is handed a :class:`~lwbc.tasks.tracking.TrackingTask` at the start of a batch
of episodes (with each world's text command) and returns absolute joint PD targets every control
step. The adapters hide how each kind is driven:

- the teacher reads ``[teacher_state | reference]`` from the task and its raw output is a residual
  on the reference joint angles, so its targets go through ``TrackingTask.targets_from_action``;
- students read the proprio observation (their :class:`~lwbc.policies.students.StudentPolicy`
  keeps the 10 Hz history itself) and the embedding of their command, encoded once per batch
  with the text encoder the checkpoint names;
- ``.onnx`` exports behave exactly like their checkpoints;
- test controllers need no checkpoint and are the metrics' own regression tests:
  ``test:reference`` (PD targets = the reference joint angles, a perfect-knowledge baseline),
  ``test:stand`` (PD targets held at the home pose, the pelvis held at its start pose as on a
  gantry, so it can neither fall nor move: every failure it gets is the rule noticing that it
  does not do what the clip does), ``test:home`` (the same PD targets on a free robot: a real,
  dynamic do-nothing controller, which a push or a randomised reset can knock over) and ``test:kinematic`` (no dynamics: the simulator state is
  set to the reference's every control step, so every tracking error is the measurement's own).

Loading checks the checkpoint's observation/action contract against this lwbc's, so a policy
trained for other layouts fails with one message instead of silently producing nonsense.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from lwbc.errors import LwbcError, choices_message
from lwbc.eval.provenance import encoder_for, file_sha256

if TYPE_CHECKING:
    from lwbc.policies.checkpoint import Policy
    from lwbc.text.encoders import TextEncoder
    from lwbc.tasks.tracking import TrackingTask

TEST_POLICIES: tuple[str, ...] = ("test:reference", "test:stand", "test:kinematic", "test:home")


class EvalPolicy:
    """Base adapter: ``start(task, commands)`` once per batch, then ``targets(task)`` every step."""

    kind: str = "test"
    needs_text: bool = False
    needs_reference: bool = False

    def __init__(self, name: str, source: str, sha256: str | None, text_encoder: str | None = None) -> None:
        self.name = name
        """Label used in the result files."""
        self.source = source
        """The file (or test policy name) it came from."""
        self.sha256 = sha256
        """SHA-256 of the file's bytes (None for test policies)."""
        self.text_encoder = text_encoder
        """Id of the text encoder a student uses (None otherwise)."""
        self.robot_mjcf = ""
        """External G1 MJCF the policy is evaluated on ('' for the built-in model; ``lwbc eval --mjcf``)."""

    @property
    def task_overrides(self) -> dict[str, object]:
        """Task settings this policy needs (robot PD gains, teacher observation set; see
        :func:`lwbc.tasks.tracking.task_overrides_for_contract`; none for test policies) and the
        external robot model when one is set (:attr:`robot_mjcf`)."""
        robot = {"robot_mjcf": self.robot_mjcf} if self.robot_mjcf else {}
        contract = getattr(getattr(self, "policy", None), "contract", None)
        if contract is None:
            return robot
        from lwbc.tasks.tracking import task_overrides_for_contract

        return {**task_overrides_for_contract(contract), **robot}

    def start(self, task: TrackingTask, commands: list[str]) -> None:
        """Forget all per-world state before a new batch of episodes (one command per world)."""

    def targets(self, task: TrackingTask) -> np.ndarray:
        """Absolute joint PD targets (N, 27) for the task's current state."""
        raise NotImplementedError

    def latent(self) -> np.ndarray | None:
        """The latent code (N, L) behind the last targets, for policies that have one (CVAE); else None."""
        return None

    def after_step(self, task: TrackingTask) -> None:
        """Called after every control step, before anything is measured (only kinematic playback acts)."""


class ReferencePolicy(EvalPolicy):
    """PD targets = the reference joint angles of the next step (the teacher's zero action)."""

    needs_reference = True

    def targets(self, task: TrackingTask) -> np.ndarray:
        """Reference joint angles of the next instant."""
        return task.targets_from_action(np.zeros((task.num_envs, task.num_actions)))


class HomePolicy(EvalPolicy):
    """``test:home``: hold the home pose by PD whatever happens (a policy that ignores every input)."""

    def targets(self, task: TrackingTask) -> np.ndarray:
        """The home joint angles for every world."""
        return np.tile(task.home, (task.num_envs, 1))


def reference_state(task: TrackingTask) -> tuple[np.ndarray, np.ndarray]:
    """(N, nq) / (N, nv) simulator state of every world's reference at the task's current time."""
    from lwbc.math import quat_to_rotmat

    f = task.ref.frame(task.clip, task.time_s)
    qpos = np.concatenate([f.root_pos_w + task.ref_offset_w, f.root_quat_wxyz, f.joint_pos], axis=1)
    ang_b = np.einsum("nji,nj->ni", quat_to_rotmat(f.root_quat_wxyz), f.root_ang_vel_w)  # free joint: body frame
    return qpos, np.concatenate([f.root_lin_vel_w, ang_b, f.joint_vel], axis=1)


class KinematicPolicy(ReferencePolicy):
    """``test:kinematic``: the state is set to the reference every control step (no dynamics).

    The targets are the reference angles (so the step in between is harmless); after the step the
    simulator is put at the reference of the new instant with :meth:`BatchedSim.teleport`, which
    recomputes the sensors there. Drivers that do not call :meth:`after_step` still get the state
    set to the reference at the start of every step, from :meth:`targets`.
    """

    def targets(self, task: TrackingTask) -> np.ndarray:
        """Set the state to the reference of the current instant, then return the next reference angles."""
        self.after_step(task)
        return super().targets(task)

    def after_step(self, task: TrackingTask) -> None:
        """Put every world at its reference state of the task's current time."""
        qpos, qvel = reference_state(task)
        task.sim.teleport(np.arange(task.num_envs), qpos, qvel)


class StillPolicy(HomePolicy):
    """``test:stand``: a robot on a stand -- PD targets held at the home pose, the pelvis held at the
    reference's start pose (position and orientation, as on a gantry) for the whole episode.

    Why the stand: a free do-nothing PD controller (``test:home``) falls under the tracking suite's
    randomised resets and pushes, and a fall hides what the success rule must show -- that a robot
    which stays where it started fails every clip that turns or travels ("heading lost" or "lost
    tracking") and passes one that stands. The joints stay dynamic; only the free joint's pose is
    set (velocity zero) with :meth:`BatchedSim.teleport` before and after every step.
    """

    def start(self, task: TrackingTask, commands: list[str]) -> None:
        """Remember every world's start pelvis pose (the reference's at the current time)."""
        qpos, _ = reference_state(task)
        self._root_qpos = qpos[:, :7].copy()

    def targets(self, task: TrackingTask) -> np.ndarray:
        """Hold the pelvis, then return the home joint angles."""
        self.after_step(task)
        return super().targets(task)

    def after_step(self, task: TrackingTask) -> None:
        """Put every world's pelvis back at its start pose, at rest; the joints keep their state."""
        sim = task.sim
        qpos, qvel = sim.qpos.copy(), sim.qvel.copy()
        qpos[:, :7], qvel[:, :6] = self._root_qpos, 0.0
        sim.teleport(np.arange(task.num_envs), qpos, qvel)


class TeacherEval(EvalPolicy):
    """A teacher (torch or ONNX): residual on the reference angles, driven through the task."""

    kind = "teacher"
    needs_reference = True

    def __init__(self, policy: Policy, name: str, source: str, sha256: str | None) -> None:
        super().__init__(name, source, sha256)
        self.policy = policy
        if policy.contract.action_offset != "reference_joint_pos":
            raise LwbcError(f"{source}: this teacher's actions are not residuals on the reference joint angles "
                            f"(contract action_offset {policy.contract.action_offset!r}); the tracking task "
                            "drives teachers exported by `lwbc train teacher`")

    def targets(self, task: TrackingTask) -> np.ndarray:
        """The teacher's absolute targets: reference angles of the next step + scale x its raw output."""
        from lwbc.policies.teacher import split_teacher_obs

        out = self.policy.act({**split_teacher_obs(task.observation(), self.policy.meta["arch"]["state_dim"]),
                               "reference_joint_pos": task.next_reference_joint_pos()})
        return np.clip(np.asarray(out, np.float64), task.joint_lo, task.joint_hi)


class StudentEval(EvalPolicy):
    """A CVAE or MLP student (torch or ONNX) following one text command per world."""

    needs_text = True

    def __init__(self, policy: Policy, encoder: TextEncoder, name: str, source: str, sha256: str | None) -> None:
        super().__init__(name, source, sha256, text_encoder=encoder.id)
        self.policy = policy
        self.kind = policy.kind
        self.encoder = encoder
        self._text_emb: np.ndarray | None = None

    def start(self, task: TrackingTask, commands: list[str]) -> None:
        """Restart the history and encode the commands once for the whole batch."""
        if len(commands) != task.num_envs:
            raise LwbcError(f"{self.source}: {len(commands)} commands for {task.num_envs} worlds")
        self.policy.reset(None)
        self._text_emb = np.ascontiguousarray(self.encoder.encode(list(commands)), np.float32)

    def targets(self, task: TrackingTask) -> np.ndarray:
        """The student's joint targets from proprio (history kept by the policy) and the command."""
        if self._text_emb is None:
            raise LwbcError(f"{self.source}: start() must be called before targets()")
        return np.asarray(self.policy.act({"proprio": task.sim.proprio_obs(), "text_emb": self._text_emb}),
                          np.float64)

    def latent(self) -> np.ndarray | None:
        """CVAE: the latent mean used for the last targets; MLP: None."""
        return self.policy.latent()


def load_eval_policy(spec: str) -> EvalPolicy:
    """A checkpoint path, shipped name, ``.onnx`` export or test policy name as an :class:`EvalPolicy`."""
    from lwbc.policies.checkpoint import KINDS, read_checkpoint, resolve_checkpoint
    from lwbc.policies.contract import check_contract

    if spec.startswith("test:"):
        classes = {"test:reference": ReferencePolicy, "test:stand": StillPolicy, "test:home": HomePolicy,
                   "test:kinematic": KinematicPolicy}
        if spec not in classes:
            raise LwbcError(choices_message("test policy", spec, TEST_POLICIES))
        return classes[spec](spec, spec, None)
    state = None
    if spec.endswith(".onnx"):
        from lwbc.policies.onnx_runtime import read_onnx_meta

        meta = read_onnx_meta(spec)
        path = Path(spec)
    else:  # read once: the metadata is checked here and the same weights are loaded below
        path = resolve_checkpoint(spec)
        meta, state = read_checkpoint(path)
    if meta.get("kind") not in KINDS:
        raise LwbcError(f"{path}: " + choices_message("policy kind", meta.get("kind"), KINDS))
    check_contract(meta)  # before the text encoder loads: a mismatch is refused at once
    from lwbc.policies.loading import load_policy, policy_from_checkpoint  # torch and rsl-rl: only now

    def open_policy(encoder: Any = None) -> Any:
        return load_policy(path, encoder=encoder) if state is None else policy_from_checkpoint(meta, state, encoder)

    name, sha = path.stem, file_sha256(path)
    if meta["kind"] == "teacher":
        return TeacherEval(open_policy(), name, str(path), sha)
    encoder = encoder_for(meta)
    return StudentEval(open_policy(encoder), encoder, name, str(path), sha)


__all__ = ["TEST_POLICIES", "EvalPolicy", "ReferencePolicy", "HomePolicy", "KinematicPolicy", "reference_state",
           "TeacherEval", "StudentEval",
           "load_eval_policy"]
