"""Observation builders, vectorised over worlds (leading axis N), and the student's proprio history
buffer (:class:`HistoryBuffer`, the one the students, their trainer and the benchmarks use).

Layouts come from ``lwbc.sim.layout``; each builder writes the named blocks in layout order and
checks every block's width, so a layout change cannot silently shift the policy's inputs.
Frames: ``_w`` world, ``_b`` the pelvis (base) frame; quaternions are (w, x, y, z).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from lwbc.errors import LwbcError
from lwbc.math import quat_to_rotmat
from lwbc.sim.layout import (
    PRIVILEGED_LAYOUT, PROPRIO_LAYOUT, TEACHER_STATE_LAYOUT, Layout, offsets, size,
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


class HistoryBuffer:
    """Per-world proprio history, oldest first, sampled every ``stride`` control steps.

    After ``reset`` a world's next ``push`` fills every slot with that observation (no zeros
    from before the episode); afterwards a sample is appended on each ``stride``-th step.
    """

    def __init__(self, steps: int, obs_dim: int, stride: int) -> None:
        self.steps, self.obs_dim, self.stride = steps, obs_dim, stride
        self.array = np.zeros((0, steps, obs_dim), np.float32)
        self._count = np.zeros(0, np.int64)
        self._fresh = np.zeros(0, bool)

    def reset(self, world_ids: np.ndarray | list[int] | None = None) -> None:
        """Mark worlds (all when None) as starting a new episode."""
        if world_ids is None or self._fresh.size == 0:
            # Before the first push every world starts fresh anyway (the world count is unknown yet).
            self._fresh[:] = True
            return
        ids = np.asarray(world_ids, np.int64)
        if ids.size and (ids.min() < 0 or ids.max() >= self._fresh.size):
            raise LwbcError(f"reset: world ids must be in [0, {self._fresh.size}), got {ids.min()}..{ids.max()}")
        self._fresh[ids] = True

    def push(self, proprio: np.ndarray) -> np.ndarray:
        """Record this control step's observations (N, obs_dim); returns which worlds' history changed."""
        n = proprio.shape[0]
        if n != self.array.shape[0]:
            self.array = np.zeros((n, self.steps, self.obs_dim), np.float32)
            self._count = np.zeros(n, np.int64)
            self._fresh = np.ones(n, bool)
        fresh = self._fresh.copy()
        due = self._count % self.stride == 0
        # Fast paths first: at batch 1 numpy's boolean indexing costs more than the copy itself.
        if fresh.any():
            self._count[fresh] = 0
            self.array[fresh] = proprio[fresh, None, :]
            due &= ~fresh
            self._fresh[:] = False
        if due.all():
            self.array[:, :-1] = self.array[:, 1:]
            self.array[:, -1] = proprio
        elif due.any():
            self.array[due, :-1] = self.array[due, 1:]
            self.array[due, -1] = proprio[due]
        self._count += 1
        return fresh | due

    def get_state(self) -> dict[str, np.ndarray]:
        """Copies of everything :meth:`push` evolves: ``array`` (N, steps, obs_dim), ``count`` and ``fresh`` (N,)."""
        return {"array": self.array.copy(), "count": self._count.copy(), "fresh": self._fresh.copy()}

    def set_state(self, state: Mapping[str, np.ndarray]) -> None:
        """Restore what :meth:`get_state` returned (a buffer of the same ``steps`` and ``obs_dim``)."""
        try:
            array, count, fresh = (np.asarray(state[k]) for k in ("array", "count", "fresh"))
        except KeyError as err:
            raise LwbcError(f"history state lacks {err}; expected keys: array, count, fresh") from None
        n = len(array) if array.ndim == 3 else -1
        if array.shape[1:] != (self.steps, self.obs_dim) or count.shape != (n,) or fresh.shape != (n,):
            raise LwbcError(f"history state shapes {array.shape}, {count.shape}, {fresh.shape}; expected "
                            f"(N, {self.steps}, {self.obs_dim}), (N,), (N,)")
        self.array, self._count, self._fresh = array.astype(np.float32), count.astype(np.int64), fresh.astype(bool)


__all__ = [
    "HistoryBuffer", "build_privileged_obs", "build_proprio_obs", "build_teacher_state",
    "projected_gravity", "quat_to_rotmat", "to_base_frame", "to_world_frame",
]
