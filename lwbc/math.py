"""Quaternions and frames, once: every stage's rotations go through these (wxyz quaternions, NumPy).

Conventions: quaternions are ``(w, x, y, z)`` along the last axis (MuJoCo's order), a rotation
``R_wb`` maps base-frame vectors to the world frame, and heading (yaw) is the angle about world z.
The expressions are written out rather than built from ``scipy.spatial.transform.Rotation``:
they run on small batches several times per control step, where the object construction would
dominate, and their exact operation order is part of every recorded number.
"""

from __future__ import annotations

import numpy as np


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a * b`` of quaternions (..., 4), broadcast over the leading axes."""
    w1, x1, y1, z1 = np.moveaxis(np.asarray(a), -1, 0)
    w2, x2, y2, z2 = np.moveaxis(np.asarray(b), -1, 0)
    return np.stack([
        w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
        w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
        w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
        w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
    ], axis=-1)


def quat_conj(q: np.ndarray) -> np.ndarray:
    """Conjugate (the inverse of a unit quaternion) of quaternions (..., 4)."""
    return np.asarray(q) * np.array([1.0, -1.0, -1.0, -1.0])


def quat_to_rotmat(quat_wxyz: np.ndarray) -> np.ndarray:
    """(N, 4) quaternions (w, x, y, z) -> (N, 3, 3) rotation matrices (body to world)."""
    q = quat_wxyz / np.linalg.norm(quat_wxyz, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    out = np.empty(q.shape[:-1] + (3, 3))
    out[..., 0, 0] = 1 - 2 * (y * y + z * z)
    out[..., 0, 1] = 2 * (x * y - w * z)
    out[..., 0, 2] = 2 * (x * z + w * y)
    out[..., 1, 0] = 2 * (x * y + w * z)
    out[..., 1, 1] = 1 - 2 * (x * x + z * z)
    out[..., 1, 2] = 2 * (y * z - w * x)
    out[..., 2, 0] = 2 * (x * z - w * y)
    out[..., 2, 1] = 2 * (y * z + w * x)
    out[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return out


def yaw_of_quat(quat_wxyz: np.ndarray) -> np.ndarray:
    """Heading (rad, about world z) of orientations (..., 4, wxyz)."""
    q = np.asarray(quat_wxyz, np.float64)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def yaw_quat(yaw_rad: float) -> np.ndarray:
    """The quaternion (4,) of a rotation by ``yaw_rad`` about world z."""
    return np.array([np.cos(yaw_rad / 2), 0.0, 0.0, np.sin(yaw_rad / 2)])


def yaw_of_rotmat(rot_wb: np.ndarray) -> np.ndarray:
    """Heading (rad) of base-to-world rotations (N, 3, 3): the angle of the body x axis in the floor plane."""
    return np.arctan2(rot_wb[:, 1, 0], rot_wb[:, 0, 0])


def yaw_rotmat(yaw_rad: np.ndarray) -> np.ndarray:
    """(N,) yaw angles -> (N, 3, 3) rotations about world z."""
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    out = np.zeros(yaw_rad.shape + (3, 3))
    out[..., 0, 0], out[..., 0, 1], out[..., 1, 0], out[..., 1, 1], out[..., 2, 2] = c, -s, s, c, 1.0
    return out


def wrap_angle_rad(angle: np.ndarray) -> np.ndarray:
    """Angles wrapped into [-pi, pi)."""
    return (np.asarray(angle, np.float64) + np.pi) % (2.0 * np.pi) - np.pi


__all__ = ["quat_mul", "quat_conj", "quat_to_rotmat", "yaw_of_quat", "yaw_quat", "yaw_of_rotmat", "yaw_rotmat",
           "wrap_angle_rad"]
