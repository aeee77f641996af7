"""Reward kernels of the ``tracker`` preset: anchor, relative-body, velocity and foot tracking.

The paper's keypoint kernel sums squared errors over all keypoints in the world frame with a
fixed 2 in the denominator, so each keypoint effectively has sigma ~= 0.53 m and a robot that
stands still while the reference turns scores 0.9. These kernels follow the motion trackers
that learn agile skills (an anchor body tracked in position and orientation, every other body
relative to the anchor, velocities, each as a *mean* squared error in a Gaussian with a sigma of
the size of the errors that matter). All are pure functions with a leading world axis N and
return (N,); sigmas are the module constants below.
"""

from __future__ import annotations

import numpy as np

from lwbc.math import yaw_of_rotmat, yaw_rotmat

ANCHOR_POS_SIGMA_M = 0.3
ANCHOR_ORI_SIGMA_RAD = 0.4
BODY_POS_SIGMA_M = 0.3
JOINT_POS_SIGMA_RAD = 0.5
ROOT_LIN_VEL_SIGMA_M_PER_S = 1.0
ROOT_ANG_VEL_SIGMA_RAD_PER_S = np.pi
FOOT_POS_SIGMA_M = 0.15
FOOT_VEL_SIGMA_M_PER_S = 0.5
SOFT_LIMIT_FRACTION = 0.95
"""Joint-limit penalty starts at this fraction of each joint's range (centred)."""


def heading_frame_positions(pos_w: np.ndarray, anchor_pos_w: np.ndarray, anchor_rot_wb: np.ndarray) -> np.ndarray:
    """Positions (N, K, 3) relative to the anchor, in its yaw-only frame (height kept, tilt not removed)."""
    rel = pos_w - anchor_pos_w[:, None, :]
    rel[..., 2] = pos_w[..., 2]  # heights stay absolute: the floor is the same for both
    rot = yaw_rotmat(yaw_of_rotmat(anchor_rot_wb))
    return np.einsum("nji,nkj->nki", rot, rel)


def rotation_angle(rot_a: np.ndarray, rot_b: np.ndarray) -> np.ndarray:
    """Angle (rad) of the rotation between two (N, 3, 3) orientations, in [0, pi]."""
    cos = (np.einsum("nij,nij->n", rot_a, rot_b) - 1.0) / 2.0
    return np.arccos(np.clip(cos, -1.0, 1.0))


def compute_anchor_pos(anchor_pos_w: np.ndarray, ref_anchor_pos_w: np.ndarray) -> np.ndarray:
    """exp(-||p - p_ref||^2 / sigma^2) of the anchor (pelvis) position, world frame."""
    return np.exp(-np.sum((anchor_pos_w - ref_anchor_pos_w) ** 2, axis=1) / ANCHOR_POS_SIGMA_M**2)


def compute_anchor_ori(anchor_rot_wb: np.ndarray, ref_anchor_rot_wb: np.ndarray) -> np.ndarray:
    """exp(-angle^2 / sigma^2) of the anchor's full orientation error, heading included."""
    return np.exp(-rotation_angle(anchor_rot_wb, ref_anchor_rot_wb) ** 2 / ANCHOR_ORI_SIGMA_RAD**2)


def compute_body_pos(body_rel: np.ndarray, ref_body_rel: np.ndarray) -> np.ndarray:
    """exp(-mean_k ||p_k - p_ref,k||^2 / sigma^2) over anchor-relative, heading-aligned keypoints (N, K, 3)."""
    return np.exp(-np.mean(np.sum((body_rel - ref_body_rel) ** 2, axis=-1), axis=1) / BODY_POS_SIGMA_M**2)


def compute_joint_pos(joint_pos: np.ndarray, ref_joint_pos: np.ndarray) -> np.ndarray:
    """exp(-mean_j (q_j - q_ref,j)^2 / sigma^2) over the actuated joints."""
    return np.exp(-np.mean((joint_pos - ref_joint_pos) ** 2, axis=1) / JOINT_POS_SIGMA_RAD**2)


def compute_root_lin_vel(lin_vel_w: np.ndarray, ref_lin_vel_w: np.ndarray) -> np.ndarray:
    """exp(-||v - v_ref||^2 / sigma^2) of the pelvis linear velocity, world frame."""
    return np.exp(-np.sum((lin_vel_w - ref_lin_vel_w) ** 2, axis=1) / ROOT_LIN_VEL_SIGMA_M_PER_S**2)


def compute_root_ang_vel(ang_vel_w: np.ndarray, ref_ang_vel_w: np.ndarray) -> np.ndarray:
    """exp(-||omega - omega_ref||^2 / sigma^2) of the pelvis angular velocity, world frame."""
    return np.exp(-np.sum((ang_vel_w - ref_ang_vel_w) ** 2, axis=1) / ROOT_ANG_VEL_SIGMA_RAD_PER_S**2)


def compute_foot_pos(foot_rel: np.ndarray, ref_foot_rel: np.ndarray) -> np.ndarray:
    """exp(-mean_feet ||p - p_ref||^2 / sigma^2), anchor-relative heading-aligned feet (N, 2, 3).

    A tight sigma: where a foot is placed relative to the body, and how high it swings, is what
    makes a step a step rather than a shuffle.
    """
    return np.exp(-np.mean(np.sum((foot_rel - ref_foot_rel) ** 2, axis=-1), axis=1) / FOOT_POS_SIGMA_M**2)


def compute_foot_vel(foot_vel_w: np.ndarray, ref_foot_vel_w: np.ndarray) -> np.ndarray:
    """exp(-mean_feet ||v - v_ref||^2 / sigma^2) of the feet's world velocities (N, 2, 3)."""
    return np.exp(-np.mean(np.sum((foot_vel_w - ref_foot_vel_w) ** 2, axis=-1), axis=1) / FOOT_VEL_SIGMA_M_PER_S**2)


def compute_contact_match(contact: np.ndarray, ref_contact: np.ndarray) -> np.ndarray:
    """Share of feet (N, 2) whose contact state equals the reference's: 1 when both match."""
    return np.mean(np.asarray(contact, bool) == np.asarray(ref_contact, bool), axis=1)


def compute_loaded_foot_speed(foot_force_n: np.ndarray, foot_vel_w: np.ndarray, threshold_n: float) -> np.ndarray:
    """Sum of the horizontal speeds (m/s) of the feet that carry more than ``threshold_n``.

    Linear in speed, not squared: a shuffle's small slides must cost as much as they are long.
    """
    loaded = foot_force_n > threshold_n
    return np.sum(loaded * np.linalg.norm(foot_vel_w[..., :2], axis=-1), axis=1)


def compute_residual_rate(residual: np.ndarray, last_residual: np.ndarray) -> np.ndarray:
    """Sum of squared changes of the residual action (raw units) between control steps.

    On the residual rather than the PD target: the reference's own motion is not penalised.
    """
    return np.sum((residual - last_residual) ** 2, axis=1)


def compute_residual_magnitude(residual: np.ndarray) -> np.ndarray:
    """Sum of squared residual actions (raw units) per world.

    In raw units, not radians: a joint with a small action scale (the wrists, 0.075 rad per unit)
    otherwise has almost no pull back to its reference, and its residual drifts (the teacher at
    iteration 9,000 held both wrist yaws 0.8 rad off, 12 units, moving no keypoint).
    """
    return np.sum(residual**2, axis=1)


def compute_soft_joint_limit(joint_pos: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Sum of how far (rad) joints are outside the central ``SOFT_LIMIT_FRACTION`` of their range."""
    mid, half = (upper + lower) / 2.0, (upper - lower) / 2.0 * SOFT_LIMIT_FRACTION
    return np.sum(np.maximum(joint_pos - (mid + half), 0.0) + np.maximum((mid - half) - joint_pos, 0.0), axis=1)


def compute_relative_tilt(projected_gravity_b: np.ndarray, ref_projected_gravity_b: np.ndarray) -> np.ndarray:
    """Squared difference of the horizontal gravity components: tilt *relative to the reference's*
    (a bow that tracks its reference costs nothing)."""
    return np.sum((projected_gravity_b[:, :2] - ref_projected_gravity_b[:, :2]) ** 2, axis=1)
