"""Human-to-robot scaling and ground handling: a canonical human motion becomes the G1's
retargeting targets (positions and orientations per frame).

Choices, in order of application:

1. **Bone-scaled skeleton.** The human's limbs keep their directions but take the robot's
   lengths: each limb segment (thigh, shin, upper arm, forearm) is scaled by the ratio of the
   robot's segment to the human's median segment length. The chain roots are the robot's own
   rigid geometry: the hips sit at the G1's hip offsets in the (human-derived) pelvis frame and
   the shoulders at the G1's shoulder offsets in the (human-derived) torso frame. A target
   skeleton built this way has the robot's proportions, so the residual error left after the
   solve measures what the robot cannot do (joint limits, the locked waist), not a size mismatch.
   The robot's offsets and lengths are measured on the model (:mod:`lwbc.motion.robot_skeleton`).
2. **Root trajectory.** The midpoint of the human's hips is scaled by the leg-length ratio
   (thigh + shin), horizontally and vertically, so stride length, walking speed and jump height
   stay consistent with the robot's shorter legs.
3. **Orientation targets** (all derived from joint positions, which is all a canonical motion
   holds): pelvis (y from the right to the left hip, z towards ``spine1``), torso (z from
   ``spine1`` to the neck, y across the shoulders), feet (heading from the ankle-to-foot
   direction, pitch relative to the clip's own stance pitch, no roll, so stance feet are flat on
   the floor normal) and hands (x along the forearm, y normal to the arm plane, which is the
   G1's elbow axis; the twist about the forearm is trusted only as far as the elbow is bent).
   The G1's foot keypoint sits on the sole under the ankle, so the foot target is the scaled
   ankle plus the robot's ankle-to-sole offset rotated by the foot target orientation.
4. **Ground.** A target foot is *standing* when it moves slower than 0.3 m/s and is within
   10 degrees of flat. The floor under the motion is the sliding-window (1 s) minimum of the
   standing feet's sole heights, carried over to frames with no standing foot nearby and
   smoothed (0.2 s); every frame is shifted down by it. Mocap floors drift by centimetres over a
   clip and this keeps each stance foot on z = 0, while flight phases (a jump, a running stride)
   keep their height because only standing feet define the floor. The G1's foot is long for its
   scaled legs, so at toe-off or heel strike its toe or heel can dip below the floor: that foot's
   target alone is raised by the depth (the leg absorbs it; the body is not lifted). Foot
   orientation weights fade from full at 2 cm above the floor to 10 % at 10 cm, since a pointed
   foot in the air is often outside the G1's ankle range.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.ndimage import gaussian_filter1d, minimum_filter1d

from lwbc.errors import LwbcError
from lwbc.motion.footlock import lock_stance_feet
from lwbc.motion.robot_skeleton import SIDES, RobotSkeleton
from lwbc.motion.skeleton import JOINT_INDEX

POS_TARGETS: tuple[str, ...] = (
    "torso", "left_elbow", "right_elbow", "left_hand", "right_hand", "left_foot", "right_foot",
    "pelvis", "left_knee", "right_knee",
)
"""Position targets: the 7 tracked keypoints (first, in ``KEYPOINT_NAMES`` order), then the
pelvis origin and the knees, which pin the base and the leg plane."""

ORI_TARGETS: tuple[str, ...] = ("pelvis", "torso", "left_foot", "right_foot", "left_hand", "right_hand")
"""Orientation targets (rotation matrices, body frame to world)."""

STANDING_SPEED_M_PER_S = 0.3
"""A target foot slower than this (and flat) is standing and defines the floor height."""
STANDING_TILT_RAD = 0.17
"""A target foot tilted less than this (about 10 degrees) from the floor normal is flat."""

FOOT_ORI_FULL_M, FOOT_ORI_FADE_M = 0.02, 0.10
"""Foot orientation keeps its full weight up to 2 cm above the floor, fading to 10 % at 10 cm."""

STANCE_FOOT_GAIN = 16.0
"""Position weight factor of a standing foot: a planted foot must stay exactly where it is, on
the floor, so the solver puts the unavoidable compromise into the pelvis and knees instead."""

LOCK_SPEED_M_PER_S, LOCK_HEIGHT_M = 0.15, 0.025
"""A standing target foot slower than this and this close to the floor is held still."""

STANCE_SMOOTH_S = 0.03
"""Gaussian smoothing (standard deviation) of the stance-foot weight over time."""

MIN_BONE_M = 0.02
"""A human segment shorter than this cannot be scaled (a broken or collapsed skeleton)."""


@dataclass(frozen=True)
class HumanProportions:
    """Median segment lengths of a human motion (left and right averaged)."""

    thigh_m: float
    shin_m: float
    upper_arm_m: float
    forearm_m: float

    @property
    def leg_m(self) -> float:
        """Thigh plus shin."""
        return self.thigh_m + self.shin_m


@dataclass(frozen=True)
class ScaleFactors:
    """Robot-over-human length ratios applied to each segment and to the root trajectory."""

    thigh: float
    shin: float
    upper_arm: float
    forearm: float
    root: float
    """Leg-length ratio, applied to the hip-midpoint trajectory."""


@dataclass(frozen=True)
class RetargetTargets:
    """Per-frame targets of the solver, in the world frame of the robot."""

    pos_w: np.ndarray
    """(T, len(POS_TARGETS), 3) target positions."""
    rot_w: np.ndarray
    """(T, len(ORI_TARGETS), 3, 3) target orientations."""
    ori_gain: np.ndarray
    """(T, len(ORI_TARGETS)) per-frame factor on each orientation weight (in [0, 1], above 1 on
    the planted feet of captured clips)."""
    twist_axis_w: np.ndarray
    """(T, len(ORI_TARGETS), 3) unit axis whose rotation error is down-weighted."""
    twist_weight: np.ndarray
    """(T, len(ORI_TARGETS)) weight in [0, 1] on the rotation error about ``twist_axis_w``."""
    scale: ScaleFactors
    ground_offset_m: np.ndarray
    """(T,) vertical shift applied to each frame (minus the floor estimate)."""
    standing: np.ndarray
    """(T, 2) left/right target foot is slow and flat (a stance foot of the source motion)."""
    ground_lift_m: np.ndarray
    """(T,) largest extra lift given to a single foot target to keep it out of the floor."""
    pos_gain: np.ndarray | None = None
    """(T, len(POS_TARGETS)) per-frame factor on each position weight (None: all 1)."""
    pos_axis_gain: np.ndarray | None = None
    """(len(POS_TARGETS), 3) constant factor on each position weight per world axis (None: all 1)."""
    planted: np.ndarray | None = None
    """(T, 2) left/right foot planted flat on the floor (captured clips, :mod:`lwbc.motion.contact`)."""
    contact: np.ndarray | None = None
    """(T, 2) left/right foot in contact, flat or pivoting (captured clips)."""
    hip_yaw_ref: np.ndarray | None = None
    """(T, 2) reference of the left/right hip yaw prior (captured clips; None: no prior)."""

    @property
    def num_frames(self) -> int:
        """Number of frames T."""
        return int(self.pos_w.shape[0])


def _joint(joints_w: np.ndarray, name: str) -> np.ndarray:
    return joints_w[:, JOINT_INDEX[name]]


def _median_length(joints_w: np.ndarray, a: str, b: str) -> float:
    return float(np.mean([
        np.median(np.linalg.norm(_joint(joints_w, b.format(s)) - _joint(joints_w, a.format(s)), axis=-1))
        for s in SIDES
    ]))


def measure_human(joints_w: np.ndarray) -> HumanProportions:
    """Median segment lengths of a (T, 22, 3) canonical motion."""
    return HumanProportions(
        thigh_m=_median_length(joints_w, "{}_hip", "{}_knee"),
        shin_m=_median_length(joints_w, "{}_knee", "{}_ankle"),
        upper_arm_m=_median_length(joints_w, "{}_shoulder", "{}_elbow"),
        forearm_m=_median_length(joints_w, "{}_elbow", "{}_wrist"),
    )


def compute_scale(robot: RobotSkeleton, human: HumanProportions, where: str) -> ScaleFactors:
    """Per-segment robot/human ratios; a collapsed human segment raises naming ``where``."""
    pairs = {"thigh": (robot.thigh_m, human.thigh_m), "shin": (robot.shin_m, human.shin_m),
             "upper_arm": (robot.upper_arm_m, human.upper_arm_m),
             "forearm": (robot.forearm_m, human.forearm_m)}
    for name, (_, human_m) in pairs.items():
        if not np.isfinite(human_m) or human_m < MIN_BONE_M:
            raise LwbcError(f"{where}: the human {name} is {human_m:.4f} m long; every limb segment "
                            f"must be at least {MIN_BONE_M} m (is the skeleton collapsed?)")
    ratios = {name: r / h for name, (r, h) in pairs.items()}
    return ScaleFactors(**ratios, root=robot.leg_m / human.leg_m)


def _unit(v: np.ndarray, where: str = "", what: str = "") -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    if where and np.any(n < 1e-9):
        raise LwbcError(f"{where}: cannot build the {what} frame (degenerate joint positions)")
    return v / np.maximum(n, 1e-12)


def frames_from_yz(y: np.ndarray, z_hint: np.ndarray, where: str, what: str) -> np.ndarray:
    """Rotation matrices (..., 3, 3) with y along ``y`` and z as close to ``z_hint`` as allowed."""
    y = _unit(y, where, what)
    z = _unit(z_hint - np.sum(z_hint * y, axis=-1, keepdims=True) * y, where, what)
    return np.stack([np.cross(y, z), y, z], axis=-1)


def frames_from_zy(z: np.ndarray, y_hint: np.ndarray, where: str, what: str) -> np.ndarray:
    """Rotation matrices (..., 3, 3) with z along ``z`` and y as close to ``y_hint`` as allowed."""
    z = _unit(z, where, what)
    y = _unit(y_hint - np.sum(y_hint * z, axis=-1, keepdims=True) * z, where, what)
    return np.stack([np.cross(y, z), y, z], axis=-1)


def _rot_z(yaw: np.ndarray) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    zero, one = np.zeros_like(yaw), np.ones_like(yaw)
    return np.stack([np.stack([c, -s, zero], -1), np.stack([s, c, zero], -1), np.stack([zero, zero, one], -1)], -2)


def _rot_y(pitch: np.ndarray) -> np.ndarray:
    c, s = np.cos(pitch), np.sin(pitch)
    zero, one = np.zeros_like(pitch), np.ones_like(pitch)
    return np.stack([np.stack([c, zero, s], -1), np.stack([zero, one, zero], -1), np.stack([-s, zero, c], -1)], -2)


def foot_frames(joints_w: np.ndarray, side: str, heading_w: np.ndarray) -> np.ndarray:
    """Foot orientations: yaw from ankle->foot, pitch relative to the clip's stance pitch, no roll.

    ``heading_w`` (T, 3) is the pelvis forward axis, mixed in a little so a foot pointing
    straight down (tiptoe) keeps a defined heading.
    """
    ankle, toe = _joint(joints_w, f"{side}_ankle"), _joint(joints_w, f"{side}_foot")
    d = toe - ankle
    horiz = np.linalg.norm(d[:, :2], axis=1)
    pitch = np.arctan2(-d[:, 2], horiz)
    height = ankle[:, 2]
    # The stance pitch is the foot's own pitch when it is lowest: the human ankle sits above the
    # toe joint even when the foot is flat, and that offset differs per skeleton.
    stance = height <= np.quantile(height, 0.2) + 0.02
    neutral = float(np.median(pitch[stance]))
    fwd = d[:, :2] / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-9) + 0.05 * heading_w[:, :2]
    yaw = np.arctan2(fwd[:, 1], fwd[:, 0])
    return _rot_z(yaw) @ _rot_y(pitch - neutral)


def hand_frames(joints_w: np.ndarray, side: str, fallback_w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Hand orientations (x along the forearm, y along the elbow axis) and the twist confidence.

    The elbow axis is the arm-plane normal forearm x upper arm; it is undefined for a straight
    arm, so the returned weight (1 when bent by 30 degrees or more) scales the twist error.
    """
    shoulder, elbow, wrist = (_joint(joints_w, f"{side}_{n}") for n in ("shoulder", "elbow", "wrist"))
    upper, fore = elbow - shoulder, wrist - elbow
    normal = np.cross(fore, upper)
    sin_bend = np.linalg.norm(normal, axis=1) / np.maximum(
        np.linalg.norm(fore, axis=1) * np.linalg.norm(upper, axis=1), 1e-12)
    weight = np.clip(sin_bend / 0.5, 0.0, 1.0)
    y_hint = _unit(normal) * weight[:, None] + fallback_w * (1.0 - weight[:, None]) + 1e-6 * fallback_w
    x = _unit(fore)
    y = _unit(y_hint - np.sum(y_hint * x, axis=1, keepdims=True) * x)
    return np.stack([x, y, np.cross(x, y)], axis=-1), weight


def ground_offsets(sole_z: np.ndarray, low_z: np.ndarray, standing: np.ndarray, fps: float,
                   window_s: float = 1.0, smooth_s: float = 0.2) -> tuple[np.ndarray, np.ndarray]:
    """Per-frame vertical offsets of the whole body and per-foot lifts keeping soles out of the floor.

    ``sole_z`` (T, 2) is the height at which each foot's flat sole would rest (its keypoint
    target plus the keypoint's depth below the sole), ``low_z`` (T, 2) the lowest target point of
    each foot (toe or heel when pitched) and ``standing`` (T, 2) marks feet that are slow and
    flat. The floor is the sliding-window minimum of the standing feet's soles, carried over to
    frames with no standing foot nearby and Gaussian-smoothed. Returns (offset_m (T,),
    lift_m (T, 2)) with ``low_z + offset_m[:, None] + lift_m >= 0`` everywhere.
    """
    candidate = np.where(standing, sole_z, np.inf).min(axis=1)
    if not np.isfinite(candidate).any():
        candidate = low_z.min(axis=1)
    size = max(1, int(round(window_s * fps)))
    floor = minimum_filter1d(candidate, size=size | 1, mode="nearest")
    known = np.isfinite(floor)
    floor = np.interp(np.arange(floor.size), np.nonzero(known)[0], floor[known])
    if smooth_s > 0:
        floor = gaussian_filter1d(floor, sigma=smooth_s * fps, mode="nearest")
    lift = np.maximum(0.0, floor[:, None] - low_z)
    return -floor, lift


def resample(joints_w: np.ndarray, fps_in: float, fps_out: float, where: str) -> np.ndarray:
    """Resample (T, 22, 3) positions to ``fps_out`` with a cubic spline through the frames."""
    if abs(fps_in - fps_out) < 1e-9:
        return joints_w.astype(np.float64, copy=True)
    t_in = np.arange(joints_w.shape[0]) / fps_in
    t_out = np.arange(0.0, t_in[-1] + 1e-9, 1.0 / fps_out)
    if t_out.size < 2:
        raise LwbcError(f"{where}: too short to resample to {fps_out:g} fps ({t_in[-1]:.3f} s)")
    return CubicSpline(t_in, joints_w, axis=0)(t_out)


def make_targets(joints_w: np.ndarray, robot: RobotSkeleton, where: str, fps: float,
                 floor_window_s: float = 1.0, floor_smooth_s: float = 0.2) -> RetargetTargets:
    """Build the solver targets from a (T, 22, 3) canonical human motion (see module notes)."""
    scale = compute_scale(robot, measure_human(joints_w), where)
    j = lambda name: _joint(joints_w, name)  # noqa: E731
    hip_mid = 0.5 * (j("left_hip") + j("right_hip"))
    r_pelvis = frames_from_yz(j("left_hip") - j("right_hip"), j("spine1") - hip_mid, where, "pelvis")
    r_torso = frames_from_zy(j("neck") - j("spine1"), j("left_shoulder") - j("right_shoulder"), where, "torso")
    root = scale.root * hip_mid - r_pelvis @ robot.hip_b.mean(axis=0)
    torso = root + r_pelvis @ robot.torso_b

    pos: dict[str, np.ndarray] = {"pelvis": root, "torso": torso}
    rot: dict[str, np.ndarray] = {"pelvis": r_pelvis, "torso": r_torso}
    twist_w = {name: np.ones(len(root)) for name in ORI_TARGETS}
    twist_axis = {name: np.tile([1.0, 0.0, 0.0], (len(root), 1)) for name in ORI_TARGETS}
    ankles = []
    for i, s in enumerate(SIDES):
        hip = root + r_pelvis @ robot.hip_b[i]
        knee = hip + scale.thigh * (j(f"{s}_knee") - j(f"{s}_hip"))
        ankle = knee + scale.shin * (j(f"{s}_ankle") - j(f"{s}_knee"))
        ankles.append(ankle)
        rot[f"{s}_foot"] = foot_frames(joints_w, s, r_pelvis[:, :, 0])
        pos[f"{s}_knee"] = knee
        pos[f"{s}_foot"] = ankle + rot[f"{s}_foot"] @ robot.sole_f[i]
        shoulder = torso + r_torso @ robot.shoulder_t[i]
        elbow = shoulder + scale.upper_arm * (j(f"{s}_elbow") - j(f"{s}_shoulder"))
        pos[f"{s}_elbow"] = elbow
        pos[f"{s}_hand"] = elbow + scale.forearm * (j(f"{s}_wrist") - j(f"{s}_elbow"))
        rot[f"{s}_hand"], twist_w[f"{s}_hand"] = hand_frames(joints_w, s, r_torso[:, :, 1])
        twist_axis[f"{s}_hand"] = rot[f"{s}_hand"][:, :, 0]

    pos_w = np.stack([pos[n] for n in POS_TARGETS], axis=1)
    low_z = np.stack([
        np.min(ankles[i][:, None, 2] + (rot[f"{s}_foot"] @ robot.sole_points_f[i].T)[:, 2], axis=1)
        for i, s in enumerate(SIDES)], axis=1)
    feet = [POS_TARGETS.index("left_foot"), POS_TARGETS.index("right_foot")]
    speed = np.linalg.norm(np.gradient(pos_w[:, feet, :2], axis=0), axis=-1) * fps
    tilt = np.stack([np.arccos(np.clip(rot[f"{s}_foot"][:, 2, 2], -1.0, 1.0)) for s in SIDES], axis=1)
    standing = (speed < STANDING_SPEED_M_PER_S) & (tilt < STANDING_TILT_RAD)
    # the G1's foot keypoint sits a little below its flat sole (the capsules' bottom)
    sole_depth = robot.sole_points_f[:, :, 2].mean(axis=1) - robot.sole_f[:, 2]
    offset, lift = ground_offsets(pos_w[:, feet, 2] + sole_depth, low_z, standing, fps, floor_window_s,
                                  floor_smooth_s)
    pos_w[..., 2] += offset[:, None]
    # A toe-off or heel strike can dip the robot's (unscaled, relatively long) foot below the
    # floor; raising only that foot lets the leg absorb it instead of lifting the whole body.
    pos_w[:, feet, 2] += lift
    # Foot orientation matters for contact; in the air the human's pointed foot often lies outside
    # the G1's ankle range, and insisting on it would bend the whole leg away from its targets.
    gain = np.ones((pos_w.shape[0], len(ORI_TARGETS)))
    clearance = low_z + offset[:, None] + lift
    # A foot whose human ankle stands still and whose target is on the floor is planted: its target
    # holds still (foot locking). The human's ankle decides, not the target: the scaled chain's
    # end moves when the pelvis moves over a still foot, which is what locking removes.
    human_speed = np.stack([np.linalg.norm(np.gradient(j(f"{s}_ankle")[:, :2], axis=0), axis=-1) * fps * scale.root
                            for s in SIDES], axis=1)
    planted = (human_speed < LOCK_SPEED_M_PER_S) & (clearance < LOCK_HEIGHT_M)
    for i, f in enumerate(feet):
        pos_w[:, f, :2] = lock_stance_feet(pos_w[:, f, :2], planted[:, i])
    for i, s in enumerate(SIDES):
        gain[:, ORI_TARGETS.index(f"{s}_foot")] = np.clip(
            1.0 - (clearance[:, i] - FOOT_ORI_FULL_M) / (FOOT_ORI_FADE_M - FOOT_ORI_FULL_M), 0.1, 1.0)
    # The stance weight fades with the target foot's speed, tilt and height, and is smoothed in time:
    # a weight that switched between frames would jolt the solution (acceleration spikes).
    stance = (np.clip(1.0 - speed / STANDING_SPEED_M_PER_S, 0.0, 1.0)
              * np.clip(1.0 - tilt / STANDING_TILT_RAD, 0.0, 1.0)
              * np.clip(1.0 - clearance / FOOT_ORI_FULL_M, 0.0, 1.0))
    stance = gaussian_filter1d(stance, sigma=STANCE_SMOOTH_S * fps, axis=0, mode="nearest")
    pos_gain = np.ones(pos_w.shape[:2])
    pos_gain[:, feet] = 1.0 + (STANCE_FOOT_GAIN - 1.0) * stance
    return RetargetTargets(
        pos_w=pos_w, rot_w=np.stack([rot[n] for n in ORI_TARGETS], axis=1), ori_gain=gain, pos_gain=pos_gain,
        twist_axis_w=np.stack([twist_axis[n] for n in ORI_TARGETS], axis=1),
        twist_weight=np.stack([twist_w[n] for n in ORI_TARGETS], axis=1),
        scale=scale, ground_offset_m=offset, standing=standing, ground_lift_m=lift.max(axis=1),
    )
