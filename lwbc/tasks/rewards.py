"""The 15 reward terms of the paper's teacher (Table "Reward Function Components").

Each term is a pure function of arrays with a leading world axis and returns the *unweighted*
value per world, shape (N,). ``REWARD_WEIGHTS`` holds the paper's weights; the task multiplies
and sums them (and logs every term's mean). The tracking kernels are shared with the evaluation
metrics so that "motion quality" means the same thing everywhere.

Interpretations where the table is terse (documented here, once):
- linear/angular velocity terms use the base (pelvis) frame, as legged-robot codebases do;
- "orientation" uses the horizontal (x, y) components of the projected gravity, the tilt of the
  base (the table's subscript reads "zy"; a level robot has both horizontal components zero);
- "hip deviation" sums hip roll and hip yaw (hip pitch must move to walk); "leg deviation"
  sums the remaining leg joints (hip pitch, knee, ankle pitch and roll);
- "single stance": while the *reference* has one foot lifted (feet height difference above
  0.05 m), the robot is rewarded with its current single-stance duration t_stance, if it lies in
  [0.1, 0.5] s.
"""

from __future__ import annotations

import numpy as np

REWARD_WEIGHTS: dict[str, float] = {
    "lin_vel_z": -0.2,
    "ang_vel_xy": -0.05,
    "joint_torque": -2e-6,
    "joint_acc": -1e-7,
    "action_rate": -0.05,
    "energy": -1e-6,
    "termination": -200.0,
    "joint_limit": -1.0,
    "orientation": -10.0,
    "feet_slide": -0.1,
    "hip_deviation": -0.03,
    "leg_deviation": -0.01,
    "keypoint_tracking": 1.0,
    "joint_tracking": 1.0,
    "single_stance": 1.5,
}
"""The paper's weights, in the table's order."""

FOOT_CONTACT_FORCE_N = 100.0
KEYPOINT_SIGMA_SQ = 2.0
JOINT_SIGMA_SQ = 4.0
STANCE_REF_LIFT_M = 0.05
STANCE_WINDOW_S = (0.1, 0.5)


def compute_lin_vel_z(base_lin_vel_b: np.ndarray) -> np.ndarray:
    """||v_z||^2 of the base, (N, 3) -> (N,)."""
    return base_lin_vel_b[:, 2] ** 2


def compute_ang_vel_xy(base_ang_vel_b: np.ndarray) -> np.ndarray:
    """||omega_xy||^2 of the base (roll and pitch rates)."""
    return np.sum(base_ang_vel_b[:, :2] ** 2, axis=1)


def compute_joint_torque(torque_nm: np.ndarray) -> np.ndarray:
    """Sum of squared joint torques, (N, J) -> (N,)."""
    return np.sum(torque_nm**2, axis=1)


def compute_joint_acc(joint_acc: np.ndarray) -> np.ndarray:
    """Sum of squared joint accelerations."""
    return np.sum(joint_acc**2, axis=1)


def compute_action_rate(action: np.ndarray, last_action: np.ndarray) -> np.ndarray:
    """Sum of squared action changes between consecutive control steps."""
    return np.sum((action - last_action) ** 2, axis=1)


def compute_energy(torque_nm: np.ndarray, joint_vel: np.ndarray) -> np.ndarray:
    """Sum over joints of the squared mechanical power |tau_i * qdot_i|^2."""
    return np.sum((torque_nm * joint_vel) ** 2, axis=1)


def compute_termination(terminated: np.ndarray) -> np.ndarray:
    """1 where the episode ended by failure this step (not by time-out)."""
    return terminated.astype(np.float64)


def compute_joint_limit(joint_pos: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Number of joints outside [lower, upper] (absolute joint angles, (N, J); limits (J,))."""
    return np.sum((joint_pos < lower) | (joint_pos > upper), axis=1).astype(np.float64)


def compute_orientation(projected_gravity_b: np.ndarray) -> np.ndarray:
    """Squared horizontal components of the gravity direction in the base frame (base tilt)."""
    return np.sum(projected_gravity_b[:, :2] ** 2, axis=1)


def compute_feet_slide(foot_force_n: np.ndarray, foot_vel_w: np.ndarray) -> np.ndarray:
    """Squared horizontal speed of each foot that presses on the ground with more than 100 N.

    foot_force_n: (N, 2) normal contact force per foot; foot_vel_w: (N, 2, 3).
    """
    in_contact = foot_force_n > FOOT_CONTACT_FORCE_N
    return np.sum(in_contact * np.sum(foot_vel_w[..., :2] ** 2, axis=-1), axis=1)


def compute_joint_deviation(joint_pos: np.ndarray, default_pos: np.ndarray, index: np.ndarray) -> np.ndarray:
    """Sum of |q - q_default| over the selected joints."""
    return np.sum(np.abs(joint_pos[:, index] - default_pos[index]), axis=1)


def compute_keypoint_tracking(keypoint_pos: np.ndarray, ref_keypoint_pos: np.ndarray) -> np.ndarray:
    """exp(-||p - p_ref||^2 / 2) over all keypoints stacked, (N, K, 3) -> (N,)."""
    err_sq = np.sum((keypoint_pos - ref_keypoint_pos) ** 2, axis=(1, 2))
    return np.exp(-err_sq / KEYPOINT_SIGMA_SQ)


def compute_joint_tracking(joint_pos: np.ndarray, ref_joint_pos: np.ndarray) -> np.ndarray:
    """exp(-||theta - theta_ref||^2 / 4) over all actuated joints, (N, J) -> (N,)."""
    err_sq = np.sum((joint_pos - ref_joint_pos) ** 2, axis=1)
    return np.exp(-err_sq / JOINT_SIGMA_SQ)


def update_stance_time(stance_time_s: np.ndarray, foot_force_n: np.ndarray, dt_s: float) -> np.ndarray:
    """Advance the single-stance timer: grows while exactly one foot is loaded, else resets to 0."""
    single = np.sum(foot_force_n > 1.0, axis=1) == 1
    return np.where(single, stance_time_s + dt_s, 0.0)


def compute_single_stance(stance_time_s: np.ndarray, ref_foot_height_m: np.ndarray) -> np.ndarray:
    """t_stance while the reference lifts one foot (height gap > 0.05 m) and t_stance in [0.1, 0.5] s.

    ref_foot_height_m: (N, 2) reference heights of the left and right foot keypoints.
    """
    ref_lifted = np.abs(ref_foot_height_m[:, 0] - ref_foot_height_m[:, 1]) > STANCE_REF_LIFT_M
    lo, hi = STANCE_WINDOW_S
    in_window = (stance_time_s >= lo) & (stance_time_s <= hi)
    return np.where(ref_lifted & in_window, stance_time_s, 0.0)
