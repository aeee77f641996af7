"""Shared rollout driver of the paper experiments: N worlds, one controller, every step recorded.

The experiments (generalisation, interpolation, latent structure, transitions, stability) all run
a batch of worlds from a clip's first frame (reference-state initialisation at t = 0) for a fixed
number of control steps and need the same trajectories; they differ only in what drives the
robot. A *controller* is a callable ``controller(step, task) -> (targets (N, 27), latent (N, Z) or
None)``; :class:`StudentAdapter` builds the student controllers (fixed text, text switching over
time, text-embedding blends and CVAE latent blends). :func:`rollout` steps the task through the
evaluation stage's control loop (:func:`lwbc.eval.loop.control_steps`).

The worlds are never reset and the tracking thresholds are switched off: a world that falls keeps
lying there and is flagged ``fallen`` from then on (a simulator failure also counts as a fall,
because the simulator puts that world back at home). The pelvis stands in for the centre of mass
in ground paths (it carries most of the G1's mass and is what the task's fall test uses).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from lwbc.errors import LwbcError
from lwbc.eval.loop import TaskStepper, control_steps
from lwbc.eval.policies import EvalPolicy, StudentEval
from lwbc.sim.randomization import RandomizationCfg
from lwbc.tasks.tracking import TaskCfg, TrackingTask

FALL_HEIGHT_M: float = TaskCfg.fall_height_m
"""Pelvis height below which the robot counts as fallen in a free rollout (the tracking task's threshold)."""
MAX_TILT_GRAVITY_Z: float = TaskCfg.max_tilt_gravity_z
"""Base-frame gravity z above which the robot counts as fallen (tilted past 60 degrees)."""


def is_fallen(base_pos_w: np.ndarray, base_quat_wxyz: np.ndarray) -> np.ndarray:
    """(T,) fallen flags from pelvis positions (T, 3) and orientations (T, 4, wxyz)."""
    quat = np.asarray(base_quat_wxyz, np.float64)
    quat = quat / np.linalg.norm(quat, axis=-1, keepdims=True)
    # z of the world's down direction seen in the base frame: -(1 - 2 (x^2 + y^2))
    gravity_z_b = -(1.0 - 2.0 * (quat[..., 1] ** 2 + quat[..., 2] ** 2))
    return (np.asarray(base_pos_w)[..., 2] < FALL_HEIGHT_M) | (gravity_z_b > MAX_TILT_GRAVITY_Z)


def fall_onsets(fallen: np.ndarray) -> np.ndarray:
    """(T,) True where the robot goes from upright to fallen (fallen at the first step is an onset)."""
    f = np.asarray(fallen, bool)
    return f & ~np.concatenate([[False], f[:-1]])


def count_falls(fallen: np.ndarray) -> int:
    """Number of upright-to-fallen transitions."""
    return int(np.sum(fall_onsets(fallen)))


Controller = Callable[[int, TrackingTask], tuple[np.ndarray, "np.ndarray | None"]]


@dataclass(frozen=True)
class Trace:
    """Everything recorded over a batch rollout (world axis first, then control steps)."""

    dt_s: float
    keypoint_pos_w: np.ndarray
    """(N, T, 7, 3) tracked keypoints after each step."""
    joint_pos: np.ndarray
    """(N, T, 27)."""
    base_pos_w: np.ndarray
    """(N, T, 3) pelvis position (the keypoints' instant)."""
    base_quat_wxyz: np.ndarray
    """(N, T, 4) pelvis orientation after each step."""
    targets_rad: np.ndarray
    """(N, T, 27) PD targets applied at each step."""
    latent: np.ndarray | None
    """(N, T, Z) latent behind each step's targets (CVAE), else None."""
    fallen: np.ndarray
    """(N, T) bool: fallen (or simulator failure) at or before each step."""
    ref_keypoint_pos_w: np.ndarray
    """(N, T, 7, 3) the start clip's reference keypoints at each step (its last frame once it ends)."""
    ref_joint_pos: np.ndarray
    """(N, T, 27)."""
    ref_root_pos_w: np.ndarray
    """(N, T, 3)."""

    @property
    def steps(self) -> int:
        """Control steps recorded."""
        return int(self.joint_pos.shape[1])

    @property
    def time_s(self) -> np.ndarray:
        """(T,) time at the end of each step."""
        return (np.arange(self.steps) + 1) * self.dt_s


def make_free_task(clips: list, clip_index: np.ndarray, seed: int, randomization: RandomizationCfg,
                   threads: int = 0, policy: EvalPolicy | None = None) -> TrackingTask:
    """A task of ``len(clip_index)`` worlds, each at its clip's first frame, that only falls can end;
    on the robot (PD gains) and observation set the ``policy``'s contract fixes."""
    n = int(len(clip_index))
    if n < 1:
        raise LwbcError("an experiment batch needs at least one world")
    cfg = TaskCfg(num_envs=n, seed=seed, threads=threads, randomization=randomization, episode_length_s=1e9,
                  curriculum=False, max_keypoint_err_m=math.inf, max_keypoint_height_err_m=math.inf, terminate=False,
                  auto_reset=False, **(policy.task_overrides if policy is not None else {}))  # type: ignore[arg-type]
    task = TrackingTask(cfg, clips)
    task.reset(np.arange(n), clip=np.asarray(clip_index, np.int64), time_s=np.zeros(n))
    return task


def rollout(task: TrackingTask, controller: Controller, steps: int) -> Trace:
    """Step ``task`` ``steps`` times with ``controller`` and record every step.

    The steps are the evaluation stage's control loop (:func:`lwbc.eval.loop.control_steps`). No
    ``after_step`` hook runs: a controller is not an evaluation policy (the test policies that need
    one act from :meth:`~lwbc.eval.policies.EvalPolicy.targets` as well)."""
    n, sim = task.num_envs, task.sim
    keypoint, q = np.zeros((n, steps, 7, 3)), np.zeros((n, steps, task.num_actions))
    base, quat = np.zeros((n, steps, 3)), np.zeros((n, steps, 4))
    targets, fallen = np.zeros((n, steps, task.num_actions)), np.zeros((n, steps), bool)
    keypoint_ref, q_ref, root_ref = np.zeros_like(keypoint), np.zeros_like(q), np.zeros_like(base)
    latents: list[np.ndarray] = []
    down = np.zeros(n, bool)
    for step in control_steps(TaskStepper(task), lambda t: controller(t, task), steps):
        t = step.t
        ref = task.ref.frame(task.clip, task.time_s)
        keypoint[:, t], q[:, t] = sim.keypoint_pos_w, sim.joint_pos
        base[:, t], quat[:, t], targets[:, t] = sim.sensor_base_pos_w, sim.base_quat_w, sim.last_targets
        keypoint_ref[:, t], q_ref[:, t], root_ref[:, t] = ref.keypoint_pos_w, ref.joint_pos, ref.root_pos_w
        down |= is_fallen(sim.base_pos_w, sim.base_quat_w) | step.sim_failed
        fallen[:, t] = down
        if step.latent is not None:
            latents.append(np.asarray(step.latent, np.float64).copy())
    latent_arr = np.stack(latents, axis=1) if len(latents) == steps and steps else None
    return Trace(task.dt_s, keypoint, q, base, quat, targets, latent_arr, fallen, keypoint_ref, q_ref, root_ref)


def policy_controller(policy: EvalPolicy, task: TrackingTask, commands: list[str]) -> Controller:
    """Any evaluation policy as a controller (teachers track the task's clip, students their command)."""
    policy.start(task, commands)

    def control(step: int, t: TrackingTask) -> tuple[np.ndarray, np.ndarray | None]:
        return policy.targets(t), policy.latent()

    return control


class StudentAdapter:
    """Drives a student with per-world text embeddings that may change or blend over time.

    The CVAE latent blend is the torch student's :meth:`~lwbc.policies.students.StudentPolicy.act_latent_blend`;
    :attr:`can_blend_latent` is False for MLP students and ONNX exports.
    """

    def __init__(self, policy: EvalPolicy) -> None:
        if not isinstance(policy, StudentEval):
            raise LwbcError(f"{policy.source}: this experiment follows text commands and needs a student "
                            f"(cvae or mlp), got a {policy.kind} policy")
        self.eval_policy = policy
        self.policy = policy.policy
        self.is_cvae = policy.kind == "cvae"
        self.can_blend_latent = self.is_cvae and hasattr(self.policy, "act_latent_blend")

    def encode(self, texts: list[str]) -> np.ndarray:
        """(K, D) float32 embeddings of ``texts``."""
        return np.ascontiguousarray(self.eval_policy.encoder.encode(list(texts)), np.float32)

    def text_controller(self, embedding_at: Callable[[int], np.ndarray]) -> Controller:
        """Controller feeding ``embedding_at(step)`` (N, D) as the text embedding at every step."""
        self.policy.reset(None)

        def control(step: int, task: TrackingTask) -> tuple[np.ndarray, np.ndarray | None]:
            emb = np.ascontiguousarray(embedding_at(step), np.float32)
            targets = self.policy.act({"proprio": task.sim.proprio_obs(), "text_emb": emb})
            return np.asarray(targets, np.float64), self.policy.latent()

        return control

    def latent_blend_controller(self, emb_a: np.ndarray, emb_b: np.ndarray, alpha: np.ndarray) -> Controller:
        """Controller decoding z = (1 - alpha) mu(history, a) + alpha mu(history, b) per world."""
        if not self.can_blend_latent:
            raise LwbcError(f"{self.eval_policy.source}: latent blending needs a torch CVAE student")
        self.policy.reset(None)

        def control(step: int, task: TrackingTask) -> tuple[np.ndarray, np.ndarray | None]:
            targets, z = self.policy.act_latent_blend(task.sim.proprio_obs(), emb_a, emb_b, alpha)
            return np.asarray(targets, np.float64), z

        return control


def jerk_per_step(pos_w: np.ndarray, dt_s: float) -> np.ndarray:
    """(..., T) norm of the third finite difference of positions (..., T, 3) in m/s^3; NaN for the first 3 steps."""
    pos = np.asarray(pos_w, np.float64)
    out = np.full(pos.shape[:-1], np.nan)
    if pos.shape[-2] >= 4:
        out[..., 3:] = np.linalg.norm(np.diff(pos, n=3, axis=-2), axis=-1) / dt_s**3
    return out


def action_rate_per_step(targets_rad: np.ndarray, dt_s: float) -> np.ndarray:
    """(..., T) ||a_t - a_{t-1}|| / dt (rad/s) of targets (..., T, J); NaN at the first step."""
    a = np.asarray(targets_rad, np.float64)
    out = np.full(a.shape[:-1], np.nan)
    if a.shape[-2] >= 2:
        out[..., 1:] = np.linalg.norm(np.diff(a, axis=-2), axis=-1) / dt_s
    return out


def to_heading_frame(xy_w: np.ndarray, yaw_rad: float) -> np.ndarray:
    """World-frame planar vectors (..., 2) in the frame of heading ``yaw_rad`` (x forward, y left)."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    v = np.asarray(xy_w, np.float64)
    return np.stack([c * v[..., 0] + s * v[..., 1], -s * v[..., 0] + c * v[..., 1]], axis=-1)


def no_perturbations() -> RandomizationCfg:
    """Randomisation config with every term and the pushes off."""
    from lwbc.sim.randomization import make_randomization_cfg

    return make_randomization_cfg(enabled=False)


def steps_for(length_s: float, dt_s: float) -> int:
    """Control steps covering ``length_s`` (at least one)."""
    return max(1, int(math.ceil(length_s / dt_s - 1e-9)))


def clip_index_of(clips: list, name: str, what: str) -> int:
    """Index of clip ``name`` ('': the first clip); an unknown name lists the library's clips."""
    names = [c.name for c in clips]
    if not name:
        return 0
    if name not in names:
        raise LwbcError(f"{what}: clip {name!r} is not in the motion library; clips: {', '.join(names[:30])}")
    return names.index(name)


def experiment_rows(episode: str, item: str, clip: str, difficulty: str, seed: int, command: str, steps: int,
                   terminated: bool, category: str, values: dict[str, float]) -> list[dict[str, object]]:
    """``metrics.csv`` rows (without policy and experiment) of one experiment episode, one per metric."""
    base = {"episode": episode, "item": item, "clip": clip, "difficulty": difficulty, "seed": seed,
            "command": command, "steps": steps, "terminated": terminated, "category": category}
    return [{**base, "metric": name, "value": float(value)} for name, value in values.items()]


def first_fall_steps(fallen: np.ndarray) -> np.ndarray:
    """(N,) steps until the first fallen step (inclusive), or T when a world never fell."""
    f = np.asarray(fallen, bool)
    any_fall = f.any(axis=1)
    return np.where(any_fall, np.argmax(f, axis=1) + 1, f.shape[1])


__all__ = ["FALL_HEIGHT_M", "MAX_TILT_GRAVITY_Z", "is_fallen", "fall_onsets", "count_falls", "Controller", "Trace", "make_free_task", "rollout", "policy_controller", "StudentAdapter",
           "jerk_per_step", "action_rate_per_step", "to_heading_frame", "no_perturbations", "steps_for",
           "clip_index_of", "experiment_rows", "first_fall_steps"]
