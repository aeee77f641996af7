"""Per-episode evaluation metrics and THE success rule, as pure functions of recorded trajectories.

Every function takes the arrays of one episode with a leading time axis T (control steps, 50 Hz).
Keypoints are (T, 7, 3) world positions in metres in the order torso, left/right elbow,
left/right hand, left/right foot (:data:`lwbc.robot.joints.KEYPOINT_NAMES`); roots (T, 3) pelvis
positions; orientations (T, 4) pelvis quaternions (w, x, y, z); joint angles (T, J) radians.
Reference arrays have the same shapes and are what the robot was asked to track at that instant.

**Success rule** (the only one; ``success`` in ``summary.json`` means exactly this): an episode
succeeds when it reaches the end of its clip (or its planned length) and at no control step

- the robot fell: pelvis below :data:`FALL_HEIGHT_M` or the base tilted more than
  :data:`MAX_TILT_DEG` from upright (reason ``fall``);
- the mean distance of the 7 keypoints to their references, world frame, exceeded
  :data:`MAX_KEYPOINT_ERROR_M` (the PHC / ProtoMotions rule; reason ``lost tracking``);
- the pelvis heading differed from the reference's by more than :data:`MAX_YAW_ERROR_DEG`
  (reason ``heading lost``);
- the simulator failed (NaN state or MuJoCo warning; reason ``simulator failure``).

Evaluation ends an episode at its first breach (:func:`judge_step`, with this priority when
several happen in one step: simulator failure, fall, lost tracking, heading lost). There is no
separate drift breach: a pelvis displaced by d moves every keypoint by about d, so the keypoint
rule catches drift, and ``root_pos_error_m`` / ``root_pos_error_max_m`` report it. Episodes
without a reference (text commands) can only fail by a fall or a simulator failure.

**Paper motion quality** (the paper's Table II footnote: "a weighted sum of keypoint and joint
errors, normalized by an exponential function to (0, 1]", with its reward table's kernels)::

    quality = 0.5 * mean_t exp(-||p_t - p_ref,t||^2 / 2) + 0.5 * mean_t exp(-||theta_t - theta_ref,t||^2 / 4)

where the squared norms sum over all keypoints / all actuated joints. Its kernels are written out
here (not taken from the training rewards) so the paper's definition stays fixed. The two kernels
are also reported on their own (``motion_quality_keypoint``, ``motion_quality_joint``), the quality
over the whole planned episode with the frames after an early end scored 0
(``motion_quality_clip``: the paper's averages only the frames an episode lasted), and the
joint error per group (legs, shoulders and elbows, wrists): a wrist held off its reference moves
no keypoint, so only the joint half and the wrist error show it.

Other definitions: keypoint errors are mean Euclidean distances (mm) over time and the chosen
keypoints, world frame (global), after subtracting each side's pelvis (root-relative), or after
also turning each side by minus its own heading (local: yaw-aligned root-relative); ``_max``
variants take the worst frame. Root errors are horizontal (x, y). Velocities come from finite
differences. Foot behaviour (:func:`compute_reference_contacts`, :func:`compute_robot_contacts`)
is in the second half of the module.
"""

from __future__ import annotations

import numpy as np

from lwbc.errors import LwbcError
from lwbc.math import wrap_angle_rad, yaw_of_quat
from lwbc.robot.joints import JOINT_NAMES_27, JOINT_NAMES_29, LEG_JOINTS

STABILITY_STEPS = 1000
"""Control steps an episode must survive to count as stable (20 s at 50 Hz)."""
QUALITY_KEYPOINT_WEIGHT = 0.5
"""Weight of the keypoint kernel in the paper's motion quality (the joint kernel gets the rest)."""
PAPER_KEYPOINT_SIGMA_SQ = 2.0
"""The paper's keypoint-tracking kernel exp(-||p - p_ref||^2 / 2)."""
PAPER_JOINT_SIGMA_SQ = 4.0
"""The paper's joint-tracking kernel exp(-||theta - theta_ref||^2 / 4)."""

FALL_HEIGHT_M = 0.35
"""Pelvis height below which the robot has fallen."""
MAX_TILT_DEG = 60.0
"""Base tilt from upright beyond which the robot has fallen."""
MAX_KEYPOINT_ERROR_M = 0.5
"""Mean keypoint distance to the reference beyond which tracking is lost."""
MAX_YAW_ERROR_DEG = 45.0
"""Pelvis heading error beyond which the heading is lost."""

JOINT_GROUPS: dict[str, tuple[str, ...]] = {
    "leg": LEG_JOINTS,
    "arm": tuple(n for n in JOINT_NAMES_29[15:] if "wrist" not in n),
    "wrist": tuple(n for n in JOINT_NAMES_29 if "wrist" in n),
}
"""Joint groups of the per-group joint errors: legs, shoulders and elbows, wrists."""

REASON_SIM_FAILURE, REASON_FALL = "simulator failure", "fall"
REASON_LOST_TRACKING, REASON_HEADING_LOST = "lost tracking", "heading lost"
FAILURE_REASONS: tuple[str, ...] = (REASON_SIM_FAILURE, REASON_FALL, REASON_LOST_TRACKING, REASON_HEADING_LOST)
"""Every failure reason, in the priority order of :func:`judge_step`."""

HAND_KEYPOINTS: tuple[int, ...] = (3, 4)
FOOT_KEYPOINTS: tuple[int, ...] = (5, 6)

CONTACT_FORCE_N = 50.0
"""A robot foot is in contact when its soles carry more than this normal force (15 % of the G1's weight)."""
LOADED_FOOT_FORCE_N = 100.0
"""A foot is loaded (its horizontal speed counts as sliding) above this normal force."""
REF_CONTACT_HEIGHT_M = 0.025
"""A reference foot keypoint (on the sole) is in contact below this height ..."""
REF_CONTACT_SPEED_M_PER_S = 0.3
"""... while moving slower than this horizontally."""
MIN_SWING_STEPS = 2
"""A touchdown needs at least this many control steps without contact before it (debounce)."""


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


def _reduce(values: np.ndarray, reduce: str) -> float:
    if reduce not in ("mean", "max"):
        raise LwbcError(f"reduce must be 'mean' or 'max', got {reduce!r}")
    return float(np.mean(values) if reduce == "mean" else np.max(values))


# -- the success rule ------------------------------------------------------------------------------
def yaw_error_deg(quat_wxyz: np.ndarray, ref_quat_wxyz: np.ndarray) -> np.ndarray:
    """(...,) absolute heading difference in degrees, wrapped (359 deg and 1 deg are 2 deg apart)."""
    return np.degrees(np.abs(wrap_angle_rad(yaw_of_quat(quat_wxyz) - yaw_of_quat(ref_quat_wxyz))))


def is_fallen(base_pos_w: np.ndarray, base_quat_wxyz: np.ndarray) -> np.ndarray:
    """(...,) pelvis below :data:`FALL_HEIGHT_M` or tilted beyond :data:`MAX_TILT_DEG`."""
    q = np.asarray(base_quat_wxyz, np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    up_z = 1.0 - 2.0 * (q[..., 1] ** 2 + q[..., 2] ** 2)  # world z of the base's z axis = cos(tilt)
    return (np.asarray(base_pos_w)[..., 2] < FALL_HEIGHT_M) | (up_z < np.cos(np.radians(MAX_TILT_DEG)))


def mean_keypoint_distance_m(keypoint_pos_w: np.ndarray, ref_keypoint_pos_w: np.ndarray) -> np.ndarray:
    """(...,) mean distance of the keypoints (..., K, 3) to their references, per frame (m)."""
    return np.mean(np.linalg.norm(np.asarray(keypoint_pos_w) - np.asarray(ref_keypoint_pos_w), axis=-1), axis=-1)


def judge_step(fallen: np.ndarray, keypoint_error_m: np.ndarray, yaw_err_deg: np.ndarray,
               sim_failed: np.ndarray, with_reference: bool = True) -> np.ndarray:
    """(N,) failure reason of each world at one step ('' where the rule holds); see the module doc."""
    failed = np.asarray(sim_failed, bool)
    out = np.full(failed.shape, "", dtype=object)
    checks = [(failed, REASON_SIM_FAILURE), (np.asarray(fallen, bool), REASON_FALL)]
    if with_reference:
        checks += [(np.asarray(keypoint_error_m) > MAX_KEYPOINT_ERROR_M, REASON_LOST_TRACKING),
                   (np.asarray(yaw_err_deg) > MAX_YAW_ERROR_DEG, REASON_HEADING_LOST)]
    for breach, reason in reversed(checks):  # the highest priority is written last
        out[breach] = reason
    return out


def first_failure(reasons: np.ndarray, dt_s: float) -> tuple[str, float]:
    """(reason, time in s at the end of that step) of the first breach in (T,) reasons; ('', nan) if none."""
    r = np.asarray(reasons, dtype=object)
    hit = np.flatnonzero(r != "")
    return ("", float("nan")) if len(hit) == 0 else (str(r[hit[0]]), float((hit[0] + 1) * dt_s))


def compute_success(terminated: bool) -> float:
    """1.0 when the episode ended without a breach of the success rule, else 0.0."""
    return 0.0 if bool(terminated) else 1.0


def compute_stability(terminated: bool, steps: int, required_steps: int = STABILITY_STEPS) -> float:
    """1.0 when the episode survived at least ``required_steps`` control steps, else 0.0."""
    return 1.0 if not bool(terminated) and int(steps) >= int(required_steps) else 0.0


# -- tracking errors -------------------------------------------------------------------------------
def compute_motion_quality(keypoint_pos_w: np.ndarray, ref_keypoint_pos_w: np.ndarray,
                           joint_pos: np.ndarray, ref_joint_pos: np.ndarray) -> float:
    """The paper's motion quality in (0, 1] (see the module doc)."""
    keypoint, keypoint_ref = _check_pair("motion quality keypoints", keypoint_pos_w, ref_keypoint_pos_w, 3)
    q, q_ref = _check_pair("motion quality joints", joint_pos, ref_joint_pos, 2)
    if len(keypoint) != len(q):
        raise LwbcError(f"motion quality: {len(keypoint)} keypoint frames but {len(q)} joint frames")
    keypoint_term, joint_term = compute_motion_quality_terms(keypoint, keypoint_ref, q, q_ref)
    return QUALITY_KEYPOINT_WEIGHT * keypoint_term + (1.0 - QUALITY_KEYPOINT_WEIGHT) * joint_term


def compute_motion_quality_over_clip(quality: float, steps: int, planned_steps: int) -> float:
    """The paper's motion quality over the whole planned episode, the frames after an early end
    scoring 0: ``quality * steps / planned_steps``.

    The paper's quality averages only the frames an episode lasted, so a robot that loses the clip
    in its first second, near its start pose, can outscore one that tracks it to the end (the
    robot on a stand: 0.751 against the teacher's 0.738 on the tracking suite)."""
    if planned_steps < 1 or steps < 0:
        raise LwbcError(f"motion quality over the clip: need planned_steps >= 1 and steps >= 0, "
                        f"got {planned_steps} and {steps}")
    return float(quality) * min(int(steps), int(planned_steps)) / int(planned_steps)


def compute_motion_quality_terms(keypoint_pos_w: np.ndarray, ref_keypoint_pos_w: np.ndarray,
                                 joint_pos: np.ndarray, ref_joint_pos: np.ndarray) -> tuple[float, float]:
    """The two kernels of the paper's motion quality, (keypoint, joint), each in (0, 1]: which half
    of the quality is lost (the quality is their :data:`QUALITY_KEYPOINT_WEIGHT`-weighted sum)."""
    keypoint, keypoint_ref = _check_pair("motion quality keypoints", keypoint_pos_w, ref_keypoint_pos_w, 3)
    q, q_ref = _check_pair("motion quality joints", joint_pos, ref_joint_pos, 2)
    squared = np.sum((keypoint - keypoint_ref) ** 2, axis=(1, 2))
    keypoint_term = float(np.mean(np.exp(-squared / PAPER_KEYPOINT_SIGMA_SQ)))
    joint_term = float(np.mean(np.exp(-np.sum((q - q_ref) ** 2, axis=1) / PAPER_JOINT_SIGMA_SQ)))
    return keypoint_term, joint_term


def compute_keypoint_error_mm(keypoint_pos_w: np.ndarray, ref_keypoint_pos_w: np.ndarray,
                              keypoints: tuple[int, ...] | None = None, reduce: str = "mean") -> float:
    """Keypoint distance to the reference, world frame (mm): mean over time, or the worst frame's mean.

    ``keypoints`` picks a subset (e.g. :data:`HAND_KEYPOINTS`); None uses all of them.
    """
    keypoint, keypoint_ref = _check_pair("keypoint error", keypoint_pos_w, ref_keypoint_pos_w, 3)
    if keypoints is not None:
        keypoint, keypoint_ref = keypoint[:, list(keypoints)], keypoint_ref[:, list(keypoints)]
    return 1000.0 * _reduce(mean_keypoint_distance_m(keypoint, keypoint_ref), reduce)


def compute_root_relative_keypoint_error_mm(keypoint_pos_w: np.ndarray, ref_keypoint_pos_w: np.ndarray,
                                            root_pos_w: np.ndarray, ref_root_pos_w: np.ndarray) -> float:
    """Mean keypoint distance after subtracting each trajectory's own root position (mm)."""
    root, root_ref = _check_pair("root-relative keypoint error roots", root_pos_w, ref_root_pos_w, 2)
    keypoint, keypoint_ref = _check_pair("root-relative keypoint error", keypoint_pos_w, ref_keypoint_pos_w, 3)
    return compute_keypoint_error_mm(keypoint - root[:, None, :], keypoint_ref - root_ref[:, None, :])


def _heading_frame(keypoint: np.ndarray, root: np.ndarray, quat: np.ndarray) -> np.ndarray:
    """Keypoints relative to the pelvis, turned by minus the pelvis heading (x forward, y left)."""
    yaw = yaw_of_quat(quat)[:, None]
    rel = keypoint - root[:, None, :]
    c, s = np.cos(yaw), np.sin(yaw)
    return np.stack([c * rel[..., 0] + s * rel[..., 1], -s * rel[..., 0] + c * rel[..., 1], rel[..., 2]], axis=-1)


def compute_local_keypoint_error_mm(keypoint_pos_w: np.ndarray, ref_keypoint_pos_w: np.ndarray,
                                    root_pos_w: np.ndarray, ref_root_pos_w: np.ndarray,
                                    root_quat_wxyz: np.ndarray, ref_root_quat_wxyz: np.ndarray) -> float:
    """Mean keypoint distance in each side's own heading frame at its own pelvis (pose only, mm)."""
    keypoint, keypoint_ref = _check_pair("local keypoint error", keypoint_pos_w, ref_keypoint_pos_w, 3)
    root, root_ref = _check_pair("local keypoint error roots", root_pos_w, ref_root_pos_w, 2)
    quat, quat_ref = _check_pair("local keypoint error orientations", root_quat_wxyz, ref_root_quat_wxyz, 2)
    return compute_keypoint_error_mm(_heading_frame(keypoint, root, quat),
                                     _heading_frame(keypoint_ref, root_ref, quat_ref))


def compute_root_position_error_m(root_pos_w: np.ndarray, ref_root_pos_w: np.ndarray, reduce: str = "mean") -> float:
    """Horizontal pelvis distance to the reference (m), mean over time or the worst frame."""
    root, root_ref = _check_pair("root position error", root_pos_w, ref_root_pos_w, 2)
    return _reduce(np.linalg.norm(root[:, :2] - root_ref[:, :2], axis=-1), reduce)


def compute_root_yaw_error_deg(root_quat_wxyz: np.ndarray, ref_root_quat_wxyz: np.ndarray,
                               reduce: str = "mean") -> float:
    """Pelvis heading error (deg, wrapped), mean over time or the worst frame."""
    quat, quat_ref = _check_pair("root yaw error", root_quat_wxyz, ref_root_quat_wxyz, 2)
    return _reduce(yaw_error_deg(quat, quat_ref), reduce)


MIN_TRAVEL_FOR_RATIO_M = 0.5
"""A reference travelling less than this (net, horizontal) has no travel ratio (NaN): a ratio of small
displacements is noise."""


def compute_travel_ratio(root_pos_w: np.ndarray, ref_root_pos_w: np.ndarray,
                         min_ref_travel_m: float = MIN_TRAVEL_FOR_RATIO_M) -> float:
    """Net horizontal pelvis travel along the reference's net travel direction, over the reference's
    net travel (1: as far as the reference, 0: stood still, < 0: went the other way); NaN when the
    reference travels less than ``min_ref_travel_m``."""
    root, root_ref = _check_pair("travel ratio", root_pos_w, ref_root_pos_w, 2)
    ref = root_ref[-1, :2] - root_ref[0, :2]
    length = float(np.linalg.norm(ref))
    if length < min_ref_travel_m:
        return float("nan")
    return float(np.dot(root[-1, :2] - root[0, :2], ref) / length ** 2)


def compute_final_yaw_error_deg(root_quat_wxyz: np.ndarray, ref_root_quat_wxyz: np.ndarray) -> float:
    """Pelvis heading error at the episode's last frame (deg, wrapped): where a turn ended up."""
    quat, quat_ref = _check_pair("final yaw error", root_quat_wxyz, ref_root_quat_wxyz, 2)
    return float(yaw_error_deg(quat[-1:], quat_ref[-1:])[0])


def compute_root_velocity_error(root_pos_w: np.ndarray, ref_root_pos_w: np.ndarray, dt_s: float) -> float:
    """Mean pelvis linear velocity error (m/s, 3-D, finite differences); 0 for a single frame."""
    root, root_ref = _check_pair("root velocity error", root_pos_w, ref_root_pos_w, 2)
    if len(root) < 2:
        return 0.0
    return float(np.mean(np.linalg.norm(_diff(root, 1, dt_s) - _diff(root_ref, 1, dt_s), axis=-1)))


def compute_joint_error_rad(joint_pos: np.ndarray, ref_joint_pos: np.ndarray) -> float:
    """Mean absolute joint-angle error over time and joints (rad)."""
    q, q_ref = _check_pair("joint error", joint_pos, ref_joint_pos, 2)
    return float(np.mean(np.abs(q - q_ref)))


def joint_group_columns(group: str, num_joints: int) -> list[int]:
    """Columns of a joint group (:data:`JOINT_GROUPS`) in a (T, 27) or (T, 29) joint array."""
    if group not in JOINT_GROUPS:
        raise LwbcError(f"unknown joint group {group!r}; valid: {', '.join(JOINT_GROUPS)}")
    names = {27: JOINT_NAMES_27, 29: JOINT_NAMES_29}.get(num_joints)
    if names is None:
        raise LwbcError(f"joint groups need 27 or 29 joint columns, got {num_joints}")
    return [i for i, n in enumerate(names) if n in JOINT_GROUPS[group]]


def compute_joint_group_error_rad(joint_pos: np.ndarray, ref_joint_pos: np.ndarray, group: str) -> float:
    """Mean absolute joint-angle error (rad) over time and the joints of one group (``leg``, ``arm``,
    ``wrist``): a policy that holds its wrists 0.7 rad off the reference, which moves no keypoint,
    shows here and nowhere else."""
    q, q_ref = _check_pair("joint error", joint_pos, ref_joint_pos, 2)
    cols = joint_group_columns(group, q.shape[1])
    return float(np.mean(np.abs(q[:, cols] - q_ref[:, cols])))


def compute_velocity_error(keypoint_pos_w: np.ndarray, ref_keypoint_pos_w: np.ndarray, dt_s: float) -> float:
    """Mean keypoint velocity error (m/s); 0 for a single-frame episode."""
    keypoint, keypoint_ref = _check_pair("velocity error", keypoint_pos_w, ref_keypoint_pos_w, 3)
    if len(keypoint) < 2:
        return 0.0
    return float(np.mean(np.linalg.norm(_diff(keypoint, 1, dt_s) - _diff(keypoint_ref, 1, dt_s), axis=-1)))


def compute_acceleration_error(keypoint_pos_w: np.ndarray, ref_keypoint_pos_w: np.ndarray, dt_s: float) -> float:
    """Mean keypoint acceleration error (m/s^2); 0 for episodes shorter than 3 frames."""
    keypoint, keypoint_ref = _check_pair("acceleration error", keypoint_pos_w, ref_keypoint_pos_w, 3)
    if len(keypoint) < 3:
        return 0.0
    return float(np.mean(np.linalg.norm(_diff(keypoint, 2, dt_s) - _diff(keypoint_ref, 2, dt_s), axis=-1)))


def compute_jerk(keypoint_pos_w: np.ndarray, dt_s: float) -> float:
    """Mean norm of the keypoints' third time derivative (m/s^3); 0 below 4 frames."""
    keypoint = np.asarray(keypoint_pos_w, np.float64)
    if keypoint.ndim != 3:
        raise LwbcError(f"jerk: keypoints must be (T, K, 3), got {keypoint.shape}")
    if len(keypoint) < 4:
        return 0.0
    return float(np.mean(np.linalg.norm(_diff(keypoint, 3, dt_s), axis=-1)))


# -- foot behaviour --------------------------------------------------------------------------------
def compute_foot_sliding(foot_lin_vel_w: np.ndarray, foot_contact_force_n: np.ndarray,
                         force_threshold_n: float = LOADED_FOOT_FORCE_N) -> float:
    """Loaded-foot slide: mean horizontal speed (m/s) of loaded feet; (T, F, 3) velocities, (T, F) forces."""
    vel, force = np.asarray(foot_lin_vel_w, np.float64), np.asarray(foot_contact_force_n, np.float64)
    if vel.ndim != 3 or vel.shape[-1] != 3 or force.shape != vel.shape[:2]:
        raise LwbcError(f"foot sliding: velocities must be (T, F, 3) and forces (T, F), got {vel.shape} "
                        f"and {force.shape}")
    loaded = force > force_threshold_n
    if not loaded.any():
        return 0.0
    return float(np.mean(np.linalg.norm(vel[..., :2], axis=-1)[loaded]))


def compute_robot_contacts(foot_contact_force_n: np.ndarray) -> np.ndarray:
    """(T, 2) left/right contact of the robot's feet from their normal forces (N)."""
    return np.asarray(foot_contact_force_n, np.float64) > CONTACT_FORCE_N


def compute_reference_contacts(foot_pos_w: np.ndarray, dt_s: float) -> np.ndarray:
    """(T, 2) contact of the reference's feet: sole keypoint low and nearly still (horizontal speed).

    ``foot_pos_w`` are the (T, 2, 3) left/right foot keypoints; a frame's speed is the backward
    difference (forward at the first frame).
    """
    feet = np.asarray(foot_pos_w, np.float64)
    if feet.ndim != 3 or feet.shape[1:] != (2, 3):
        raise LwbcError(f"reference contacts: foot keypoints must be (T, 2, 3), got {feet.shape}")
    speed = np.zeros(feet.shape[:2])
    if len(feet) > 1:
        step = np.linalg.norm(_diff(feet[..., :2], 1, dt_s), axis=-1)
        speed[1:], speed[0] = step, step[0]
    return (feet[..., 2] < REF_CONTACT_HEIGHT_M) & (speed < REF_CONTACT_SPEED_M_PER_S)


def _contacts(contacts: np.ndarray) -> np.ndarray:
    c = np.asarray(contacts, bool)
    if c.ndim != 2 or c.shape[1] != 2 or len(c) < 1:
        raise LwbcError(f"foot contacts must be (T >= 1, 2) left/right flags, got {c.shape}")
    return c


def compute_single_support_share(contacts: np.ndarray) -> float:
    """Share of frames with exactly one foot in contact."""
    return float(np.mean(_contacts(contacts).sum(axis=1) == 1))


def compute_touchdowns_per_s(contacts: np.ndarray, dt_s: float) -> float:
    """Touchdowns per foot per second: contact onsets after >= :data:`MIN_SWING_STEPS` steps in the air."""
    c = _contacts(contacts)
    if dt_s <= 0:
        raise LwbcError(f"dt_s must be positive, got {dt_s}")
    count = 0
    for foot in c.T:
        air = 0
        for touching in foot:
            count += int(touching and air >= MIN_SWING_STEPS)
            air = 0 if touching else air + 1
    return count / (c.shape[1] * len(c) * dt_s)


def compute_contact_agreement(contacts: np.ndarray, ref_contacts: np.ndarray) -> float:
    """Share of frames whose left and right contact states both match the reference's."""
    c, r = _contacts(contacts), _contacts(ref_contacts)
    if c.shape != r.shape:
        raise LwbcError(f"contact agreement: {c.shape} robot flags but {r.shape} reference flags")
    return float(np.mean(np.all(c == r, axis=1)))


__all__ = [
    "STABILITY_STEPS", "QUALITY_KEYPOINT_WEIGHT", "PAPER_KEYPOINT_SIGMA_SQ", "PAPER_JOINT_SIGMA_SQ",
    "FALL_HEIGHT_M", "MAX_TILT_DEG", "MAX_KEYPOINT_ERROR_M", "MAX_YAW_ERROR_DEG", "FAILURE_REASONS",
    "REASON_SIM_FAILURE", "REASON_FALL", "REASON_LOST_TRACKING", "REASON_HEADING_LOST", "HAND_KEYPOINTS",
    "FOOT_KEYPOINTS", "CONTACT_FORCE_N", "LOADED_FOOT_FORCE_N", "REF_CONTACT_HEIGHT_M", "REF_CONTACT_SPEED_M_PER_S",
    "MIN_SWING_STEPS", "wrap_angle_rad", "yaw_error_deg", "is_fallen", "mean_keypoint_distance_m",
    "judge_step", "first_failure", "compute_success", "compute_stability", "compute_motion_quality",
    "compute_keypoint_error_mm", "compute_root_relative_keypoint_error_mm", "compute_local_keypoint_error_mm",
    "compute_root_position_error_m", "compute_root_yaw_error_deg", "compute_root_velocity_error",
    "compute_joint_error_rad", "compute_joint_group_error_rad", "joint_group_columns", "JOINT_GROUPS",
    "compute_motion_quality_terms", "compute_motion_quality_over_clip", "compute_velocity_error", "compute_acceleration_error", "compute_jerk",
    "compute_foot_sliding", "compute_robot_contacts", "compute_reference_contacts", "compute_single_support_share",
    "compute_touchdowns_per_s", "compute_contact_agreement",
]
