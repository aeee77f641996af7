"""Per-episode evaluation metrics as pure functions of recorded trajectories.

Every function takes the arrays of one episode with a leading time axis T (control steps, 50 Hz)
and returns one float. Keypoints are (T, K, 3) world positions in metres, joint angles (T, J) in
radians. Reference arrays have the same shapes and are what the robot was asked to track at the
same instants.

Definitions (the numbers in ``summary.json`` mean exactly this):

- **motion quality** (the paper's Table II footnote: "a weighted sum of keypoint and joint
  errors, normalized by an exponential function to (0, 1]", with the reward table's kernels)::

      quality = 0.5 * mean_t exp(-||p_t - p_ref,t||^2 / 2) + 0.5 * mean_t exp(-||theta_t - theta_ref,t||^2 / 4)

  where ||p_t - p_ref,t||^2 sums the squared errors of all keypoints and ||theta - theta_ref||^2
  those of all actuated joints; the two kernels are the teacher's tracking rewards
  (:func:`lwbc.train.rewards.compute_keypoint_tracking` / ``compute_joint_tracking``), so 1 is
  perfect tracking and the value falls towards 0 as either error grows.
- **keypoint error (mm)**: mean over time and keypoints of the Euclidean distance, world frame
  (global) or after subtracting each side's root position (root-relative: the pose error without
  the drift of the whole body).
- **joint error (rad)**: mean over time and joints of |theta - theta_ref|.
- **velocity / acceleration error**: mean keypoint speed / acceleration error (m/s, m/s^2), from
  finite differences of both trajectories.
- **jerk (m/s^3)**: mean norm of the third finite difference of the robot's keypoints (smoothness;
  needs no reference).
- **foot sliding (m/s)**: mean horizontal speed of the feet while they are loaded (normal force
  above :data:`FOOT_CONTACT_FORCE_N`), over all loaded foot-steps; 0 when no foot is loaded.
- **success**: 1 when the episode reached its planned end without a termination (fall, tilt, lost
  tracking, simulator failure), else 0.
- **stability**: success over at least :data:`STABILITY_STEPS` control steps (the paper: "success
  rate over 1000 steps under perturbations"); 0 for an episode that ran fewer steps.
"""

from __future__ import annotations

import numpy as np

from lwbc.errors import LwbcError
from lwbc.train.rewards import FOOT_CONTACT_FORCE_N, compute_joint_tracking, compute_keypoint_tracking

STABILITY_STEPS = 1000
"""Control steps an episode must survive to count as stable (20 s at 50 Hz)."""

QUALITY_KEYPOINT_WEIGHT = 0.5
"""Weight of the keypoint kernel in motion quality (the joint kernel gets the rest)."""


def _check_pair(name: str, value: np.ndarray, ref: np.ndarray, ndim: int) -> tuple[np.ndarray, np.ndarray]:
    a, b = np.asarray(value, np.float64), np.asarray(ref, np.float64)
    if a.shape != b.shape or a.ndim != ndim or a.shape[0] < 1:
        raise LwbcError(f"{name}: trajectory and reference must share one shape with {ndim} axes and T >= 1, "
                        f"got {a.shape} and {b.shape}")
    return a, b


def _diff(x: np.ndarray, order: int, dt_s: float) -> np.ndarray:
    if dt_s <= 0:
        raise LwbcError(f"dt_s must be positive, got {dt_s}")
    return np.diff(x, n=order, axis=0) / dt_s**order


def compute_motion_quality(keypoint_pos_w: np.ndarray, ref_keypoint_pos_w: np.ndarray,
                           joint_pos: np.ndarray, ref_joint_pos: np.ndarray) -> float:
    """Motion quality in (0, 1]: 0.5 mean keypoint kernel + 0.5 mean joint kernel (see module doc)."""
    kp, kp_ref = _check_pair("motion quality keypoints", keypoint_pos_w, ref_keypoint_pos_w, 3)
    q, q_ref = _check_pair("motion quality joints", joint_pos, ref_joint_pos, 2)
    if len(kp) != len(q):
        raise LwbcError(f"motion quality: {len(kp)} keypoint frames but {len(q)} joint frames")
    kp_term = float(np.mean(compute_keypoint_tracking(kp, kp_ref)))
    joint_term = float(np.mean(compute_joint_tracking(q, q_ref)))
    return QUALITY_KEYPOINT_WEIGHT * kp_term + (1.0 - QUALITY_KEYPOINT_WEIGHT) * joint_term


def compute_keypoint_error_mm(keypoint_pos_w: np.ndarray, ref_keypoint_pos_w: np.ndarray) -> float:
    """Mean keypoint distance to the reference, world frame, in millimetres."""
    kp, kp_ref = _check_pair("keypoint error", keypoint_pos_w, ref_keypoint_pos_w, 3)
    return 1000.0 * float(np.mean(np.linalg.norm(kp - kp_ref, axis=-1)))


def compute_root_relative_keypoint_error_mm(keypoint_pos_w: np.ndarray, ref_keypoint_pos_w: np.ndarray,
                                            root_pos_w: np.ndarray, ref_root_pos_w: np.ndarray) -> float:
    """Mean keypoint distance after subtracting each trajectory's own root position (mm)."""
    root, root_ref = _check_pair("root-relative keypoint error roots", root_pos_w, ref_root_pos_w, 2)
    kp, kp_ref = _check_pair("root-relative keypoint error", keypoint_pos_w, ref_keypoint_pos_w, 3)
    return compute_keypoint_error_mm(kp - root[:, None, :], kp_ref - root_ref[:, None, :])


def compute_joint_error_rad(joint_pos: np.ndarray, ref_joint_pos: np.ndarray) -> float:
    """Mean absolute joint-angle error over time and joints (rad)."""
    q, q_ref = _check_pair("joint error", joint_pos, ref_joint_pos, 2)
    return float(np.mean(np.abs(q - q_ref)))


def compute_velocity_error(keypoint_pos_w: np.ndarray, ref_keypoint_pos_w: np.ndarray, dt_s: float) -> float:
    """Mean keypoint velocity error (m/s); 0 for a single-frame episode."""
    kp, kp_ref = _check_pair("velocity error", keypoint_pos_w, ref_keypoint_pos_w, 3)
    if len(kp) < 2:
        return 0.0
    return float(np.mean(np.linalg.norm(_diff(kp, 1, dt_s) - _diff(kp_ref, 1, dt_s), axis=-1)))


def compute_acceleration_error(keypoint_pos_w: np.ndarray, ref_keypoint_pos_w: np.ndarray, dt_s: float) -> float:
    """Mean keypoint acceleration error (m/s^2); 0 for episodes shorter than 3 frames."""
    kp, kp_ref = _check_pair("acceleration error", keypoint_pos_w, ref_keypoint_pos_w, 3)
    if len(kp) < 3:
        return 0.0
    return float(np.mean(np.linalg.norm(_diff(kp, 2, dt_s) - _diff(kp_ref, 2, dt_s), axis=-1)))


def compute_jerk(keypoint_pos_w: np.ndarray, dt_s: float) -> float:
    """Mean norm of the keypoints' third time derivative (m/s^3); 0 below 4 frames."""
    kp = np.asarray(keypoint_pos_w, np.float64)
    if kp.ndim != 3:
        raise LwbcError(f"jerk: keypoints must be (T, K, 3), got {kp.shape}")
    if len(kp) < 4:
        return 0.0
    return float(np.mean(np.linalg.norm(_diff(kp, 3, dt_s), axis=-1)))


def compute_foot_sliding(foot_lin_vel_w: np.ndarray, foot_contact_force_n: np.ndarray,
                         force_threshold_n: float = FOOT_CONTACT_FORCE_N) -> float:
    """Mean horizontal speed (m/s) of loaded feet; (T, F, 3) velocities, (T, F) normal forces."""
    vel, force = np.asarray(foot_lin_vel_w, np.float64), np.asarray(foot_contact_force_n, np.float64)
    if vel.ndim != 3 or vel.shape[-1] != 3 or force.shape != vel.shape[:2]:
        raise LwbcError(f"foot sliding: velocities must be (T, F, 3) and forces (T, F), got {vel.shape} "
                        f"and {force.shape}")
    loaded = force > force_threshold_n
    if not loaded.any():
        return 0.0
    return float(np.mean(np.linalg.norm(vel[..., :2], axis=-1)[loaded]))


def compute_success(terminated: bool) -> float:
    """1.0 when the episode ended without a termination, else 0.0."""
    return 0.0 if bool(terminated) else 1.0


def compute_stability(terminated: bool, steps: int, required_steps: int = STABILITY_STEPS) -> float:
    """1.0 when the episode survived at least ``required_steps`` control steps, else 0.0."""
    return 1.0 if not bool(terminated) and int(steps) >= int(required_steps) else 0.0


__all__ = [
    "STABILITY_STEPS", "QUALITY_KEYPOINT_WEIGHT", "compute_motion_quality", "compute_keypoint_error_mm",
    "compute_root_relative_keypoint_error_mm", "compute_joint_error_rad", "compute_velocity_error",
    "compute_acceleration_error", "compute_jerk", "compute_foot_sliding", "compute_success",
    "compute_stability",
]
