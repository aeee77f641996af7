"""Vectorised lookup of reference motions for many worlds at once.

All clips of a motion library are concatenated into flat arrays so that the reference state of
N worlds, each at its own clip and time, is a handful of fancy-indexing operations. Poses between
frames are linearly interpolated (quaternions by normalised lerp, adequate at 50 fps).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from lwbc.errors import LwbcError
from lwbc.math import quat_conj, quat_mul


class ClipLike(Protocol):
    """What the reference needs from one retargeted clip (a motion-library clip satisfies it)."""

    name: str
    difficulty: str
    fps: float
    root_pos_w: np.ndarray      # (T, 3)
    root_quat_wxyz: np.ndarray  # (T, 4) w, x, y, z
    joint_pos: np.ndarray       # (T, J) absolute joint angles
    joint_vel: np.ndarray       # (T, J)
    keypoint_pos_w: np.ndarray  # (T, K, 3)


@dataclass(frozen=True)
class ReferenceFrame:
    """Reference quantities of N worlds at one instant."""

    root_pos_w: np.ndarray       # (N, 3)
    root_quat_wxyz: np.ndarray   # (N, 4) w, x, y, z
    root_lin_vel_w: np.ndarray   # (N, 3)
    root_ang_vel_w: np.ndarray   # (N, 3)
    joint_pos: np.ndarray        # (N, J)
    joint_vel: np.ndarray        # (N, J)
    keypoint_pos_w: np.ndarray   # (N, K, 3)


def _angular_velocity_w(quat: np.ndarray, fps: float) -> np.ndarray:
    """World-frame angular velocity from consecutive orientations (central differences)."""
    q = quat / np.linalg.norm(quat, axis=-1, keepdims=True)
    nxt = np.concatenate([q[1:], q[-1:]])
    prv = np.concatenate([q[:1], q[:-1]])
    dq = quat_mul(nxt, quat_conj(prv))  # rotation from prv to nxt, world frame
    dq *= np.sign(dq[:, :1] + 1e-12)
    angle = 2.0 * np.arctan2(np.linalg.norm(dq[:, 1:], axis=-1), dq[:, 0])
    axis = dq[:, 1:] / np.maximum(np.linalg.norm(dq[:, 1:], axis=-1, keepdims=True), 1e-12)
    span = np.full(len(q), 2.0)
    span[0] = span[-1] = 1.0
    if len(q) < 2:
        return np.zeros((len(q), 3))
    return axis * (angle / (span / fps))[:, None]


FOOT_KEYPOINTS = slice(5, 7)
"""Left and right foot in the keypoint order (torso, elbows, hands, feet)."""
CONTACT_HEIGHT_M = 0.03
"""A reference foot is planted when its sole keypoint is this close to the clip's lowest sole height..."""
CONTACT_SPEED_M_PER_S = 0.5
"""... and it moves slower than this horizontally."""


def reference_foot_contact(foot_pos_w: np.ndarray, fps: float) -> np.ndarray:
    """(T, 2) bool contact states of a clip's (T, 2, 3) foot keypoints, from height and speed.

    The floor is taken as the lowest sole height of the clip (retargeted clips stand on z = 0,
    mocap clips may not), so a foot counts as planted within ``CONTACT_HEIGHT_M`` of it.
    """
    pos = np.asarray(foot_pos_w, np.float64)
    if len(pos) < 2:
        return np.ones(pos.shape[:2], dtype=bool)
    speed = np.linalg.norm(np.gradient(pos[..., :2], 1.0 / fps, axis=0), axis=-1)
    floor = pos[..., 2].min()
    return (pos[..., 2] - floor < CONTACT_HEIGHT_M) & (speed < CONTACT_SPEED_M_PER_S)


class ReferenceMotions:
    """Flat, concatenated clips with per-clip offsets for batched time lookup."""

    def __init__(self, clips: list[ClipLike]) -> None:
        if not clips:
            raise LwbcError("the motion library holds no clips")
        fps = {float(c.fps) for c in clips}
        if len(fps) != 1:
            raise LwbcError(f"all clips must share one frame rate, got {sorted(fps)}")
        self.fps = fps.pop()
        self.names = [c.name for c in clips]
        self.difficulty = np.array([c.difficulty for c in clips])
        self.num_frames = np.array([len(c.joint_pos) for c in clips], dtype=np.int64)
        self.start = np.concatenate([[0], np.cumsum(self.num_frames)[:-1]]).astype(np.int64)
        self.duration_s = (self.num_frames - 1) / self.fps
        self.root_pos_w = np.concatenate([c.root_pos_w for c in clips])
        self.root_quat_wxyz = np.concatenate([c.root_quat_wxyz for c in clips])
        self.joint_pos = np.concatenate([c.joint_pos for c in clips])
        self.joint_vel = np.concatenate([c.joint_vel for c in clips])
        self.keypoint_pos_w = np.concatenate([c.keypoint_pos_w for c in clips])
        self.root_lin_vel_w = np.concatenate([np.gradient(c.root_pos_w, 1.0 / self.fps, axis=0)
                                              if len(c.root_pos_w) > 1 else np.zeros_like(c.root_pos_w)
                                              for c in clips])
        self.root_ang_vel_w = np.concatenate([_angular_velocity_w(c.root_quat_wxyz, self.fps) for c in clips])
        feet = [np.asarray(c.keypoint_pos_w)[:, FOOT_KEYPOINTS] for c in clips]
        self.foot_vel_w = np.concatenate([np.gradient(f, 1.0 / self.fps, axis=0) if len(f) > 1 else np.zeros_like(f)
                                          for f in feet])
        """(F, 2, 3) left/right foot keypoint velocities, world frame."""
        self.foot_contact = np.concatenate([reference_foot_contact(f, self.fps) for f in feet])
        """(F, 2) bool: the reference foot is planted (see :func:`reference_foot_contact`)."""

    @property
    def num_clips(self) -> int:
        """Number of clips."""
        return len(self.names)

    def _index(self, clip: np.ndarray, time_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        last = self.num_frames[clip] - 1
        f = np.clip(time_s * self.fps, 0.0, last)
        i0 = np.floor(f).astype(np.int64)
        i1 = np.minimum(i0 + 1, last)
        alpha = f - i0
        return self.start[clip] + i0, self.start[clip] + i1, alpha

    def frame(self, clip: np.ndarray, time_s: np.ndarray) -> ReferenceFrame:
        """Interpolated reference of each world; times past a clip's end hold its last frame."""
        a, b, alpha = self._index(np.asarray(clip), np.asarray(time_s, dtype=np.float64))
        w = alpha[:, None]

        def lerp(x: np.ndarray) -> np.ndarray:
            wx = w.reshape(w.shape + (1,) * (x.ndim - 2))
            return x[a] * (1.0 - wx) + x[b] * wx

        qa, qb = self.root_quat_wxyz[a], self.root_quat_wxyz[b]
        qb = np.where(np.sum(qa * qb, axis=1, keepdims=True) < 0, -qb, qb)
        quat = qa * (1.0 - w) + qb * w
        quat /= np.linalg.norm(quat, axis=1, keepdims=True)
        return ReferenceFrame(
            root_pos_w=lerp(self.root_pos_w), root_quat_wxyz=quat,
            root_lin_vel_w=lerp(self.root_lin_vel_w), root_ang_vel_w=lerp(self.root_ang_vel_w),
            joint_pos=lerp(self.joint_pos), joint_vel=lerp(self.joint_vel),
            keypoint_pos_w=lerp(self.keypoint_pos_w),
        )

    def foot_state(self, clip: np.ndarray, time_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Reference foot contacts (N, 2) bool (nearest frame) and foot velocities (N, 2, 3) (interpolated)."""
        a, b, alpha = self._index(np.asarray(clip), np.asarray(time_s, dtype=np.float64))
        contact = np.where((alpha < 0.5)[:, None], self.foot_contact[a], self.foot_contact[b])
        w = alpha[:, None, None]
        return contact, self.foot_vel_w[a] * (1.0 - w) + self.foot_vel_w[b] * w

    def keypoints_at(self, clip: np.ndarray, time_s: np.ndarray) -> np.ndarray:
        """Only the keypoints (N, K, 3) at the given times (cheaper than a full frame)."""
        a, b, alpha = self._index(np.asarray(clip), np.asarray(time_s, dtype=np.float64))
        w = alpha[:, None, None]
        return self.keypoint_pos_w[a] * (1.0 - w) + self.keypoint_pos_w[b] * w
