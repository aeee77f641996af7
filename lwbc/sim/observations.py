"""Observation builders, vectorised over worlds (leading axis N), and the student's history buffer.

Layouts come from ``lwbc.sim.layout``; each builder writes the named blocks in layout order and
checks every block's width, so a layout change cannot silently shift the policy's inputs.
Frames: ``_w`` world, ``_b`` the pelvis (base) frame; quaternions are (w, x, y, z).
"""

from __future__ import annotations

import numpy as np

from lwbc.errors import LwbcError
from lwbc.math import quat_to_rotmat
from lwbc.sim.layout import (
    PRIVILEGED_LAYOUT, PROPRIO_LAYOUT, STUDENT_HISTORY_RATE_HZ, STUDENT_HISTORY_STEPS,
    TEACHER_STATE_LAYOUT, Layout, offsets, size,
)


def to_base_frame(rot_wb: np.ndarray, vec_w: np.ndarray) -> np.ndarray:
    """Express world vectors in the base frame: (N, 3, 3) with (N, 3) or (N, K, 3) -> same shape."""
    if vec_w.ndim == 2:
        return np.matmul(vec_w[:, None, :], rot_wb)[:, 0]
    return np.matmul(vec_w, rot_wb)  # row vectors times R is R^T v


def to_world_frame(rot_wb: np.ndarray, vec_b: np.ndarray) -> np.ndarray:
    """Express base-frame vectors in the world frame: (N, 3, 3) with (N, 3) or (N, K, 3)."""
    if vec_b.ndim == 2:
        return np.matmul(rot_wb, vec_b[:, :, None])[:, :, 0]
    return np.matmul(vec_b, rot_wb.transpose(0, 2, 1))


def projected_gravity(rot_wb: np.ndarray) -> np.ndarray:
    """Unit gravity direction (0, 0, -1) in the base frame, (N, 3)."""
    return -rot_wb[:, 2, :]


def _assemble(layout: Layout, name: str, blocks: dict[str, np.ndarray]) -> np.ndarray:
    """Concatenate ``blocks`` (each (N, ...)) into an (N, size(layout)) array, checking widths."""
    slices = offsets(layout)
    n = next(iter(blocks.values())).shape[0]
    out = np.empty((n, size(layout)))
    for block, sl in slices.items():
        value = blocks[block]
        width = sl.stop - sl.start
        flat = value.reshape(value.shape[0], -1) if value.ndim > 1 else value[:, None]
        if flat.shape != (n, width):
            raise LwbcError(f"{name} block {block!r} must be ({n}, {width}), got {tuple(flat.shape)}")
        out[:, sl] = flat
    return out


def build_proprio_obs(joint_pos_rel: np.ndarray, joint_vel: np.ndarray, base_lin_vel_b: np.ndarray,
                      base_ang_vel_b: np.ndarray, projected_gravity_b: np.ndarray,
                      last_action: np.ndarray) -> np.ndarray:
    """The student's proprioceptive observation o_t, (N, 90), in ``PROPRIO_LAYOUT`` order.

    ``joint_pos_rel`` and ``last_action`` are relative to the home pose.
    """
    return _assemble(PROPRIO_LAYOUT, "proprio observation", {
        "joint_pos": joint_pos_rel, "joint_vel": joint_vel, "base_lin_vel_b": base_lin_vel_b,
        "base_ang_vel_b": base_ang_vel_b, "projected_gravity_b": projected_gravity_b,
        "last_action": last_action,
    })


def build_privileged_obs(static_friction: np.ndarray, dynamic_friction: np.ndarray,
                         restitution: np.ndarray, joint_armature: np.ndarray, link_mass: np.ndarray,
                         external_force_b: np.ndarray, external_torque_b: np.ndarray) -> np.ndarray:
    """The simulation-only facts of the teacher state, (N, 64), in ``PRIVILEGED_LAYOUT`` order."""
    return _assemble(PRIVILEGED_LAYOUT, "privileged observation", {
        "static_friction": static_friction, "dynamic_friction": dynamic_friction,
        "restitution": restitution, "joint_armature": joint_armature, "link_mass": link_mass,
        "external_force_b": external_force_b, "external_torque_b": external_torque_b,
    })


def build_teacher_state(base_lin_vel_b: np.ndarray, base_ang_vel_b: np.ndarray,
                        projected_gravity_b: np.ndarray, keypoint_pos_b: np.ndarray,
                        joint_pos_rel: np.ndarray, joint_vel: np.ndarray, last_action: np.ndarray,
                        privileged: np.ndarray) -> np.ndarray:
    """The teacher's robot state s_t, (N, 175), in ``TEACHER_STATE_LAYOUT`` order.

    ``keypoint_pos_b`` is (N, 7, 3), flattened keypoint-major.
    """
    return _assemble(TEACHER_STATE_LAYOUT, "teacher state", {
        "base_lin_vel_b": base_lin_vel_b, "base_ang_vel_b": base_ang_vel_b,
        "projected_gravity_b": projected_gravity_b, "keypoint_pos_b": keypoint_pos_b,
        "joint_pos": joint_pos_rel, "joint_vel": joint_vel, "last_action": last_action,
        "privileged": privileged,
    })


class ObservationHistory:
    """Per-world ring buffer of observations sampled every ``decimation`` control steps.

    The student sees its last ``steps`` observations at 10 Hz (2 s). ``reset`` fills a world's
    whole buffer with its current observation; each ``append`` advances every world's own step
    counter and stores the observation of the worlds whose counter reaches a multiple of
    ``decimation``, so sampling is phase-locked to each world's reset.
    """

    def __init__(self, num_envs: int, obs_dim: int, steps: int = STUDENT_HISTORY_STEPS,
                 decimation: int = 5) -> None:
        if num_envs < 1 or obs_dim < 1 or steps < 1 or decimation < 1:
            raise LwbcError(f"history needs num_envs, obs_dim, steps, decimation >= 1, got "
                            f"{num_envs}, {obs_dim}, {steps}, {decimation}")
        self.num_envs, self.obs_dim, self.steps, self.decimation = num_envs, obs_dim, steps, decimation
        self._buf = np.zeros((num_envs, steps, obs_dim))
        self._head = np.zeros(num_envs, dtype=np.int64)  # slot the next sample goes to (the oldest)
        self._count = np.zeros(num_envs, dtype=np.int64)
        self._rows = np.arange(num_envs)
        self._ring = np.arange(steps)

    @classmethod
    def for_control_rate(cls, num_envs: int, obs_dim: int, control_hz: float,
                         rate_hz: float = STUDENT_HISTORY_RATE_HZ,
                         steps: int = STUDENT_HISTORY_STEPS) -> ObservationHistory:
        """A history sampled at ``rate_hz`` for a policy running at ``control_hz``."""
        ratio = control_hz / rate_hz
        if ratio < 1 or abs(ratio - round(ratio)) > 1e-9:
            raise LwbcError(f"history rate {rate_hz} Hz must divide the control rate {control_hz} Hz")
        return cls(num_envs, obs_dim, steps, int(round(ratio)))

    def _check(self, obs: np.ndarray, rows: int) -> None:
        if obs.shape != (rows, self.obs_dim):
            raise LwbcError(f"history expects observations of shape ({rows}, {self.obs_dim}), got {obs.shape}")

    def reset(self, world_ids: np.ndarray, obs: np.ndarray) -> None:
        """Fill the given worlds' buffers with their (k, obs_dim) current observations."""
        ids = np.asarray(world_ids, dtype=np.int64)
        self._check(obs, len(ids))
        self._buf[ids] = obs[:, None, :]
        self._head[ids] = 0
        self._count[ids] = 0

    def append(self, obs: np.ndarray) -> np.ndarray:
        """Record one control step's (N, obs_dim) observations; return the worlds that sampled."""
        self._check(obs, self.num_envs)
        self._count += 1
        due = np.flatnonzero(self._count % self.decimation == 0)
        if len(due):
            self._buf[due, self._head[due]] = obs[due]
            self._head[due] = (self._head[due] + 1) % self.steps
        return due

    def get(self) -> np.ndarray:
        """(N, steps, obs_dim) history, oldest first, newest sample last."""
        order = (self._head[:, None] + self._ring[None, :]) % self.steps
        return self._buf[self._rows[:, None], order]

    def flat(self) -> np.ndarray:
        """(N, steps * obs_dim) history, oldest first."""
        return self.get().reshape(self.num_envs, -1)


__all__ = [
    "ObservationHistory", "build_privileged_obs", "build_proprio_obs", "build_teacher_state",
    "projected_gravity", "quat_to_rotmat", "to_base_frame", "to_world_frame",
]
