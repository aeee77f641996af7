"""Kinematic building blocks of the built-in motion library.

A rigid human skeleton driven by continuous-time inputs (pelvis pose, spine bend, foot poses,
hand targets), analytic two-link IK for the limbs, foot trajectories from a footstep plan and a
pelvis height that keeps the legs within reach and makes flight phases ballistic.

Skeleton: SMPL-neutral-like proportions of a ~1.70 m adult, in metres, canonical frame (x
forward, y left, z up). Offsets are from the parent joint, in the parent's frame, left side
shown (the right side mirrors y):

============  ============  =====================================================
joint         parent        offset or bone length
============  ============  =====================================================
left_hip      pelvis        (-0.005, 0.07, -0.09)
left_knee     left_hip      thigh 0.38
left_ankle    left_knee     shin 0.40; the ankle is 0.08 above a flat sole
left_foot     left_ankle    (0.12, 0, -0.06): the toe joint, 0.02 above the floor
spine1        pelvis        (-0.02, 0, 0.11)
spine2        spine1        (0.02, 0, 0.135)
spine3        spine2        (0, 0, 0.055)
neck          spine3        (-0.02, 0, 0.215)
head          neck          (0.05, 0, 0.09); the crown is ~0.15 above it (1.70 m)
left_collar   spine3        (-0.01, 0.07, 0.12)
left_shoulder left_collar   (-0.01, 0.12, 0.04): shoulders 1.40 m high, 0.38 m apart
left_elbow    left_shoulder upper arm 0.26
left_wrist    left_elbow    forearm 0.25
============  ============  =====================================================

Standing, the pelvis is 0.94 m high, the knees are bent 18 degrees (close to the G1's default
stance) and the ankles are 0.19 m apart.
Foot soles are modelled by two points in the foot frame (heel and toe), which pivot during
heel strike and push-off so stance feet never slide.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np
from scipy.interpolate import interp1d
from scipy.spatial.transform import Rotation

from lwbc.errors import LwbcError

THIGH_M = 0.38
SHIN_M = 0.40
UPPER_ARM_M = 0.26
FOREARM_M = 0.25
ANKLE_HEIGHT_M = 0.08
STANCE_HALF_WIDTH_M = 0.095
"""Lateral distance of each ankle from the body midline in a relaxed stance."""
LEG_REACH_M = 0.985 * (THIGH_M + SHIN_M)
"""Longest hip-ankle distance used, short of full extension so the knee always keeps a bend."""
STAND_LEG_M = 0.768
GRAVITY_MPS2 = 9.81

HIP_OFFSET = np.array([-0.005, 0.07, -0.09])
SPINE_OFFSETS = (np.array([-0.02, 0.0, 0.11]), np.array([0.02, 0.0, 0.135]), np.array([0.0, 0.0, 0.055]))
NECK_OFFSET = np.array([-0.02, 0.0, 0.215])
HEAD_OFFSET = np.array([0.05, 0.0, 0.09])
COLLAR_OFFSET = np.array([-0.01, 0.07, 0.12])
SHOULDER_OFFSET = np.array([-0.01, 0.12, 0.04])
TOE_OFFSET_F = np.array([0.12, 0.0, -0.06])
TOE_SOLE_F = np.array([0.12, 0.0, -ANKLE_HEIGHT_M])
HEEL_SOLE_F = np.array([-0.05, 0.0, -ANKLE_HEIGHT_M])
SIDES = (1.0, -1.0)
"""Sign of +y for side index 0 (left) and 1 (right)."""

STAND_PELVIS_Z_M = float(ANKLE_HEIGHT_M - HIP_OFFSET[2] + np.sqrt(
    STAND_LEG_M**2 - (STANCE_HALF_WIDTH_M - HIP_OFFSET[1]) ** 2 - HIP_OFFSET[0] ** 2))


def smootherstep(x: np.ndarray | float) -> np.ndarray:
    """Quintic 0→1 ramp with zero velocity and acceleration at both ends (input clipped to [0, 1])."""
    x = np.clip(x, 0.0, 1.0)
    return x * x * x * (x * (6.0 * x - 15.0) + 10.0)


def window(t: np.ndarray, t_on: float, t_off: float, ramp_s: float) -> np.ndarray:
    """1 between t_on + ramp and t_off - ramp, 0 outside [t_on, t_off], smooth ramps in between."""
    return smootherstep((t - t_on) / ramp_s) * smootherstep((t_off - t) / ramp_s)


def rot_zy(yaw: np.ndarray, pitch: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotations Rz(yaw) @ Ry(pitch); positive pitch tips the x axis (toes) down."""
    cz, sz, cy, sy = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch)
    zero = np.zeros_like(cz)
    return np.stack([np.stack([cz * cy, -sz, cz * sy], -1),
                     np.stack([sz * cy, cz, sz * sy], -1),
                     np.stack([-sy, zero, cy], -1)], -2)


def heading_axes(yaw: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Horizontal forward and left unit vectors (N, 2) for heading angles (N,)."""
    fwd = np.stack([np.cos(yaw), np.sin(yaw)], -1)
    return fwd, np.stack([-fwd[..., 1], fwd[..., 0]], -1)


def two_link_ik(root: np.ndarray, target: np.ndarray, pole: np.ndarray,
                len1_m: float, len2_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Analytic two-link IK: (middle, end) joints (N, 3), the middle bent towards ``pole``.

    Bone lengths are exact; an unreachable target is approached along the root-target line.
    """
    d_vec = target - root
    dist = np.linalg.norm(d_vec, axis=-1, keepdims=True)
    u = d_vec / np.maximum(dist, 1e-12)
    d = np.clip(dist, abs(len1_m - len2_m) + 1e-6, (len1_m + len2_m) * (1.0 - 1e-9))
    along = (len1_m**2 - len2_m**2 + d * d) / (2.0 * d)
    off = np.sqrt(np.maximum(len1_m**2 - along * along, 0.0))
    v = pole - np.sum(pole * u, -1, keepdims=True) * u
    v /= np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)
    return root + along * u + off * v, root + d * u


@dataclass
class BodyInputs:
    """Continuous-time drive of the skeleton, sampled on a time grid (time is axis 0 of every array).

    Side axis: 0 = left, 1 = right. ``hand_rel_c`` and ``elbow_pole_c`` are in the chest frame,
    the hand target relative to the shoulder.
    """

    t_s: np.ndarray
    pelvis_pos_w: np.ndarray
    pelvis_ypr: np.ndarray
    spine_rotvec: np.ndarray
    head_pitch: np.ndarray
    ankle_pos_w: np.ndarray
    foot_yaw: np.ndarray
    foot_pitch: np.ndarray
    hand_rel_c: np.ndarray
    elbow_pole_c: np.ndarray

    def resample(self, t_s: np.ndarray) -> "BodyInputs":
        """Linearly interpolate every input onto ``t_s`` (inside the original time span)."""
        vals = {f.name: interp1d(self.t_s, getattr(self, f.name), axis=0, assume_sorted=True)(t_s)
                for f in fields(self) if f.name != "t_s"}
        return BodyInputs(t_s=t_s, **vals)


def pelvis_rotations(ypr: np.ndarray) -> np.ndarray:
    """(T, 3, 3) pelvis rotations Rz(yaw) @ Ry(pitch) @ Rx(roll) from (T, 3) angles."""
    c, s = np.cos(ypr[:, 2]), np.sin(ypr[:, 2])
    one, zero = np.ones_like(c), np.zeros_like(c)
    rx = np.stack([np.stack([one, zero, zero], -1), np.stack([zero, c, -s], -1), np.stack([zero, s, c], -1)], -2)
    return rot_zy(ypr[:, 0], ypr[:, 1]) @ rx


def hip_positions(pelvis_pos_w: np.ndarray, rot_pelvis: np.ndarray) -> np.ndarray:
    """(T, 2, 3) hip joint positions (left, right)."""
    return np.stack([pelvis_pos_w + rot_pelvis @ (HIP_OFFSET * [1.0, s, 1.0]) for s in SIDES], 1)


def _mv(rot: np.ndarray, vec: np.ndarray) -> np.ndarray:
    return np.einsum("tij,...tj->...ti", rot, vec) if vec.ndim > 1 else rot @ vec


def assemble_joints(b: BodyInputs) -> np.ndarray:
    """Forward kinematics and limb IK: (T, 22, 3) joints in SMPL order from the body inputs."""
    n = b.t_s.shape[0]
    j = np.zeros((n, 22, 3))
    rp = pelvis_rotations(b.pelvis_ypr)
    r_bend = Rotation.from_rotvec(b.spine_rotvec / 3.0).as_matrix()
    j[:, 0] = b.pelvis_pos_w
    rot = rp
    parent = b.pelvis_pos_w
    for idx, off in zip((3, 6, 9), SPINE_OFFSETS):
        j[:, idx] = parent + _mv(rot, off)
        parent, rot = j[:, idx], rot @ r_bend
    r_chest = rot
    j[:, 12] = j[:, 9] + _mv(r_chest, NECK_OFFSET)
    j[:, 15] = j[:, 12] + _mv(r_chest @ rot_zy(np.zeros(n), b.head_pitch), HEAD_OFFSET)
    hips = hip_positions(b.pelvis_pos_w, rp)
    up = np.array([0.0, 0.0, 1.0])
    pelvis_fwd = np.concatenate([heading_axes(b.pelvis_ypr[:, 0])[0], np.zeros((n, 1))], -1)
    for side, sign in enumerate(SIDES):
        flip = np.array([1.0, sign, 1.0])
        collar = j[:, 9] + _mv(r_chest, COLLAR_OFFSET * flip)
        shoulder = collar + _mv(r_chest, SHOULDER_OFFSET * flip)
        elbow, wrist = two_link_ik(shoulder, shoulder + _mv(r_chest, b.hand_rel_c[:, side]),
                                   _mv(r_chest, b.elbow_pole_c[:, side]), UPPER_ARM_M, FOREARM_M)
        rf = rot_zy(b.foot_yaw[:, side], b.foot_pitch[:, side])
        foot_fwd = np.concatenate([heading_axes(b.foot_yaw[:, side])[0], np.zeros((n, 1))], -1)
        knee, ankle = two_link_ik(hips[:, side], b.ankle_pos_w[:, side],
                                  foot_fwd + pelvis_fwd + 0.6 * up, THIGH_M, SHIN_M)
        for name, pos in (("hip", hips[:, side]), ("knee", knee), ("ankle", ankle),
                          ("foot", ankle + _mv(rf, TOE_OFFSET_F)), ("collar", collar),
                          ("shoulder", shoulder), ("elbow", elbow), ("wrist", wrist)):
            j[:, _JOINT[("left_", "right_")[side] + name]] = pos
    return j


_JOINT = {n: i for i, n in enumerate((
    "pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2",
    "left_ankle", "right_ankle", "spine3", "left_foot", "right_foot", "neck",
    "left_collar", "right_collar", "head", "left_shoulder", "right_shoulder",
    "left_elbow", "right_elbow", "left_wrist", "right_wrist"))}


def foot_frames(ankle_w: np.ndarray, toe_w: np.ndarray) -> np.ndarray:
    """(..., 3, 3) foot rotations (yaw, pitch; no roll) recovered from ankle and toe joints."""
    v = toe_w - ankle_w
    yaw = np.arctan2(v[..., 1], v[..., 0])
    pitch = np.arctan2(TOE_OFFSET_F[2], TOE_OFFSET_F[0]) - np.arctan2(v[..., 2], np.hypot(v[..., 0], v[..., 1]))
    return rot_zy(yaw.ravel(), pitch.ravel()).reshape(*yaw.shape, 3, 3)


def sole_points_w(joints_w: np.ndarray) -> np.ndarray:
    """(T, 2, 2, 3) heel and toe sole points of the left and right foot (z = 0 on a flat floor)."""
    out = np.zeros(joints_w.shape[:1] + (2, 2, 3))
    for side, (ia, it) in enumerate(((_JOINT["left_ankle"], _JOINT["left_foot"]),
                                     (_JOINT["right_ankle"], _JOINT["right_foot"]))):
        rf = foot_frames(joints_w[:, ia], joints_w[:, it])
        for k, p in enumerate((HEEL_SOLE_F, TOE_SOLE_F)):
            out[:, side, k] = joints_w[:, ia] + rf @ p
    return out


@dataclass(frozen=True)
class GaitCfg:
    """Step timing and foot shape of a gait; each table is interpolated over body speed (m/s)."""

    speeds_mps: tuple[float, ...]
    """Body speeds at which the tables are given, increasing."""
    period_s: tuple[float, ...]
    """Time between consecutive lift-offs (one step)."""
    swing_s: tuple[float, ...]
    """Time a foot is in the air per step; longer than ``period_s`` gives flight phases."""
    swing_height_m: tuple[float, ...]
    """Extra ankle lift at mid-swing."""
    half_width_m: tuple[float, ...]
    """Lateral ankle offset from the body path."""
    push_pitch_per_m: float = 0.7
    """Push-off heel lift (rad) per metre of forward foot travel in the coming swing."""
    max_push_pitch: float = 0.9
    """Largest push-off pitch (rad)."""
    land_pitch_per_m: float = 0.26
    """Heel-strike toe lift (rad) per metre of forward foot travel in the swing just ended."""
    max_land_pitch: float = 0.35
    """Largest heel-strike toe lift (rad)."""
    land_roll_frac: float = 0.2
    """Fraction of a stance spent rolling from touch-down onto the flat foot."""
    push_roll_frac: float = 0.45
    """Fraction of a stance spent rolling from the flat foot onto the toes before lift-off."""
    max_roll_s: float = 0.3
    """Longest roll-on or roll-off."""
    swing_delay: float = 0.06
    """Fraction of the swing at each end in which the foot only rises or sets down."""
    sway_gain: float = 0.25
    """Lateral pelvis shift towards the supporting foot, as a fraction of its offset."""
    over_foot_frac: float = 0.4
    """Point of a stance (fraction from touch-down) at which the pelvis passes over the foot."""

    def __post_init__(self) -> None:
        n = len(self.speeds_mps)
        for name in ("period_s", "swing_s", "swing_height_m", "half_width_m"):
            if len(getattr(self, name)) != n:
                raise LwbcError(f"GaitCfg.{name} needs {n} values (one per speed), got {len(getattr(self, name))}")
        if n == 0 or np.any(np.diff(self.speeds_mps) <= 0):
            raise LwbcError(f"GaitCfg.speeds_mps must be non-empty and increasing, got {self.speeds_mps}")
        if np.any(2 * np.asarray(self.period_s) <= np.asarray(self.swing_s)) or min(self.swing_s) <= 0:
            raise LwbcError("GaitCfg: each swing must be positive and shorter than two step periods")
        if not 0.0 <= self.swing_delay < 0.5 or not 0.0 < self.land_roll_frac + self.push_roll_frac <= 1.0:
            raise LwbcError("GaitCfg: swing_delay must be in [0, 0.5) and the two roll fractions sum to at most 1")

    def at(self, table: str, speed_mps: float) -> float:
        """Value of a speed table (``period_s``, ``swing_s``, ...) at a body speed."""
        return float(np.interp(speed_mps, self.speeds_mps, getattr(self, table)))


def make_gait_cfg(period_s: float, swing_s: float, swing_height_m: float,
                  half_width_m: float = STANCE_HALF_WIDTH_M, **overrides: float) -> GaitCfg:
    """A gait with the same timing at every speed (stepping, side steps, turns)."""
    return GaitCfg((0.0,), (period_s,), (swing_s,), (swing_height_m,), (half_width_m,), **overrides)


def make_walk_gait_cfg() -> GaitCfg:
    """Human walking: cadence rises from 100 to 136 steps/min between 0.6 and 1.5 m/s."""
    w = STANCE_HALF_WIDTH_M
    return GaitCfg((0.0, 0.6, 1.1, 1.5), (0.55, 0.60, 0.50, 0.44), (0.42, 0.45, 0.40, 0.36),
                   (0.05, 0.05, 0.06, 0.07), (w, w, w - 0.005, w - 0.01))


def make_run_gait_cfg() -> GaitCfg:
    """Running: ~175 steps/min at 2.7 m/s with 0.21 s stance and 0.13 s flight; walk-like from rest."""
    w = STANCE_HALF_WIDTH_M
    return GaitCfg((0.0, 1.0, 2.0, 2.7), (0.42, 0.40, 0.36, 0.34), (0.34, 0.42, 0.46, 0.47),
                   (0.06, 0.09, 0.13, 0.15), (w, 0.08, 0.065, 0.06), max_land_pitch=0.2, swing_delay=0.06)


@dataclass(frozen=True)
class Path:
    """A horizontal body path on a fine time grid: position, heading and heading-frame velocity."""

    t_s: np.ndarray
    xy_w: np.ndarray
    yaw: np.ndarray
    vel_h: np.ndarray
    """(T, 2) forward and leftward speed (m/s)."""

    def at(self, t_s: float) -> tuple[np.ndarray, float, np.ndarray]:
        """(position, heading, heading-frame velocity) at one time, held constant past the ends."""
        def f(a: np.ndarray) -> np.ndarray:
            return np.array([np.interp(t_s, self.t_s, c) for c in np.atleast_2d(a.T)])
        return f(self.xy_w), float(f(self.yaw)[0]), f(self.vel_h)

    def speed(self, t_s: float) -> float:
        """Ground speed (m/s) at one time."""
        return float(np.hypot(*self.at(t_s)[2]))


def make_path(t_s: np.ndarray, vel_h: np.ndarray, yaw: np.ndarray) -> Path:
    """Integrate a heading-frame velocity (T, 2) along a heading (T,) from the origin."""
    from scipy.integrate import cumulative_trapezoid

    fwd, left = heading_axes(yaw)
    vel_w = fwd * vel_h[:, :1] + left * vel_h[:, 1:]
    return Path(t_s, cumulative_trapezoid(vel_w, t_s, axis=0, initial=0.0), yaw, vel_h)


@dataclass
class Foothold:
    """One foot placement: where the flat foot rests, when it lands and lifts, and its roll."""

    xy_w: np.ndarray
    yaw: float
    t_land: float = -np.inf
    t_lift: float = np.inf
    pitch_land: float = 0.0
    """Foot pitch at touch-down (negative: heel strike, toes up)."""
    pitch_off: float = 0.0
    """Foot pitch at lift-off (positive: push-off on the toes)."""
    swing_height_m: float = 0.0
    """Extra ankle lift of the swing that ends on this foothold."""


def standing_footholds(xy_w: np.ndarray, yaw: float, half_width_m: float = STANCE_HALF_WIDTH_M) -> list[list[Foothold]]:
    """The two feet of a relaxed stance around a body position."""
    left = heading_axes(np.array(yaw))[1]
    return [[Foothold(np.asarray(xy_w) + s * half_width_m * left, yaw)] for s in SIDES]


def plan_footholds(path: Path, gait: GaitCfg, segments: list[tuple[int, float, float]]) -> list[list[Foothold]]:
    """Footstep plan along a path: per segment (lead side, first lift-off, path stop time).

    Each foot lands where the path will be ``over_foot_frac`` into its stance, offset sideways, so
    the pelvis passes over it; a segment ends once both feet stand at the path's rest position.
    """
    holds = standing_footholds(path.xy_w[0], float(path.yaw[0]))
    for lead, t_go, t_stop in segments:
        side = lead
        t_lift = max(t_go, max(h[-1].t_land for h in holds) + 0.05)
        for _ in range(400):
            # timing from the speed in the middle of the step, so steps keep up while accelerating
            t_mid = t_lift + 0.5 * gait.at("period_s", path.speed(t_lift))
            speed = path.speed(t_mid)
            period, swing = gait.at("period_s", speed), gait.at("swing_s", speed)
            period_next = gait.at("period_s", path.speed(t_lift + period))
            t_land = t_lift + swing
            tau = t_land + gait.over_foot_frac * (period + period_next - swing)
            xy, yaw, vel = path.at(tau)
            # sideways travel widens the stance so the trailing foot closes up without crossing
            half = gait.at("half_width_m", float(np.hypot(*vel))) + 0.5 * abs(vel[1]) * period
            target = xy + SIDES[side] * half * heading_axes(np.array(yaw))[1]
            prev = holds[side][-1]
            step = target - prev.xy_w
            if tau >= t_stop and np.hypot(*step) < 0.01 and abs(yaw - prev.yaw) < 0.02:
                break
            travel = float(step @ heading_axes(np.array(0.5 * (yaw + prev.yaw)))[0])
            prev.t_lift = t_lift
            prev.pitch_off = float(np.clip(gait.push_pitch_per_m * travel, -gait.max_land_pitch, gait.max_push_pitch))
            pitch_land = float(np.clip(-gait.land_pitch_per_m * travel, -gait.max_land_pitch, gait.max_push_pitch))
            holds[side].append(Foothold(target, yaw, t_land, np.inf, pitch_land, 0.0,
                                        gait.at("swing_height_m", speed)))
            side, t_lift = 1 - side, t_lift + period
    return holds


def _rolled_ankle(hold: Foothold, pitch: np.ndarray) -> np.ndarray:
    """Ankle positions (N, 3) of a foot pivoting on its toe (pitch > 0) or heel (pitch < 0)."""
    pivot = np.where((pitch >= 0)[:, None], TOE_SOLE_F, HEEL_SOLE_F)
    yaw = np.full_like(pitch, hold.yaw)
    flat = np.array([hold.xy_w[0], hold.xy_w[1], ANKLE_HEIGHT_M])
    return flat + _mv(rot_zy(yaw, np.zeros_like(pitch)), pivot) - _mv(rot_zy(yaw, pitch), pivot)


def _swing_bulge(start: np.ndarray, end: np.ndarray, other: list[Foothold], t_mid: float,
                 clearance_m: float = 0.15) -> np.ndarray:
    """Sideways detour (2,) at mid-swing that keeps a swinging ankle clear of the standing one."""
    stance = [h for h in other if h.t_land <= t_mid <= h.t_lift]
    if not stance:
        return np.zeros(2)
    seg = end - start
    u = np.clip((stance[0].xy_w - start) @ seg / max(seg @ seg, 1e-12), 0.0, 1.0)
    away = start + u * seg - stance[0].xy_w
    dist = float(np.hypot(*away))
    if dist >= clearance_m or dist < 1e-9:
        return np.zeros(2)
    return (clearance_m - dist) * away / dist


def foot_tracks(holds: list[list[Foothold]], t_s: np.ndarray, gait: GaitCfg) -> tuple[np.ndarray, ...]:
    """Ankle position (T, 2, 3), foot yaw (T, 2) and pitch (T, 2) of both feet over time."""
    ankle, yaw, pitch = np.zeros(t_s.shape + (2, 3)), np.zeros(t_s.shape + (2,)), np.zeros(t_s.shape + (2,))
    a = gait.swing_delay
    for side, plan in enumerate(holds):
        for i, h in enumerate(plan):
            m = (t_s >= h.t_land) & (t_s <= h.t_lift)
            stance = h.t_lift - h.t_land
            roll_on = min(gait.max_roll_s, gait.land_roll_frac * stance)
            roll_off = min(gait.max_roll_s, gait.push_roll_frac * stance)
            th = (h.pitch_land * (1.0 - smootherstep((t_s[m] - h.t_land) / roll_on))
                  + h.pitch_off * smootherstep((t_s[m] - h.t_lift + roll_off) / roll_off))
            ankle[m, side], yaw[m, side], pitch[m, side] = _rolled_ankle(h, th), h.yaw, th
            if i + 1 == len(plan):
                continue
            nxt = plan[i + 1]
            m = (t_s > h.t_lift) & (t_s < nxt.t_land)
            u = (t_s[m] - h.t_lift) / (nxt.t_land - h.t_lift)
            s = smootherstep((u - a) / (1.0 - 2.0 * a))[:, None]
            a0 = _rolled_ankle(h, np.array([h.pitch_off]))[0]
            a1 = _rolled_ankle(nxt, np.array([nxt.pitch_land]))[0]
            ankle[m, side, :2] = a0[:2] + s * (a1[:2] - a0[:2]) + np.sin(np.pi * s) * _swing_bulge(
                a0[:2], a1[:2], holds[1 - side], 0.5 * (h.t_lift + nxt.t_land))
            ankle[m, side, 2] = a0[2] + smootherstep(u) * (a1[2] - a0[2]) + nxt.swing_height_m * np.sin(np.pi * u) ** 2
            yaw[m, side] = h.yaw + s[:, 0] * (nxt.yaw - h.yaw)
            pitch[m, side] = h.pitch_off + s[:, 0] * (nxt.pitch_land - h.pitch_off)
    return ankle, yaw, pitch


def flight_intervals(holds: list[list[Foothold]]) -> list[tuple[float, float]]:
    """(take-off, touch-down) times when neither foot is on the ground."""
    contacts = sorted((h.t_land, h.t_lift) for plan in holds for h in plan)
    flights, reach_s = [], contacts[0][1]
    for t_on, t_off in contacts[1:]:
        if t_on > reach_s:
            flights.append((reach_s, t_on))
        reach_s = max(reach_s, t_off)
    return flights


def contact_loads(t_s: np.ndarray, holds: list[list[Foothold]]) -> np.ndarray:
    """(T, 2) 1 where a foot is on the ground, else 0."""
    load = np.zeros(t_s.shape + (2,))
    for side, plan in enumerate(holds):
        for h in plan:
            load[(t_s >= h.t_land) & (t_s <= h.t_lift), side] = 1.0
    return load


def support_sway(t_s: np.ndarray, holds: list[list[Foothold]], path_xy_w: np.ndarray,
                 path_yaw: np.ndarray, gain: float, sigma_s: float = 0.1) -> np.ndarray:
    """(T, 2) lateral pelvis shift towards the loaded foot (weight transfer), smoothed in time."""
    from scipy.ndimage import gaussian_filter1d

    load = np.zeros(t_s.shape + (2,))
    pos = np.zeros(t_s.shape + (2, 2))
    for side, plan in enumerate(holds):
        for h in plan:
            m = (t_s >= h.t_land) & (t_s <= h.t_lift)
            load[m, side], pos[m, side] = 1.0, h.xy_w
    total = load.sum(1)
    support = np.where(total[:, None] > 0, (load[..., None] * pos).sum(1) / np.maximum(total, 1)[:, None], path_xy_w)
    left = heading_axes(path_yaw)[1]
    lateral = gain * np.sum((support - path_xy_w) * left, -1)
    return gaussian_filter1d(lateral, sigma_s / (t_s[1] - t_s[0]), mode="nearest")[:, None] * left


def _hermite(u: np.ndarray, p0: float, m0: float, p1: float, m1: float) -> np.ndarray:
    u2, u3 = u * u, u * u * u
    return (2 * u3 - 3 * u2 + 1) * p0 + (u3 - 2 * u2 + u) * m0 + (3 * u2 - 2 * u3) * p1 + (u3 - u2) * m1


def pelvis_height(t_s: np.ndarray, z_nom: np.ndarray, hips_w: np.ndarray, pelvis_z_ref: np.ndarray,
                  ankle_w: np.ndarray, flights: list[tuple[float, float]],
                  sigma_s: float = 0.03, blend_s: float = 0.12) -> np.ndarray:
    """Pelvis height: the nominal height lowered smoothly where a leg would over-reach, with
    ballistic arcs in flight phases joined C1 to the supported parts.

    ``hips_w`` are hip positions computed with the pelvis at ``pelvis_z_ref``. Every correction
    only lowers the pelvis, so the legs stay within reach.
    """
    from scipy.ndimage import gaussian_filter1d, maximum_filter1d

    dt = t_s[1] - t_s[0]
    d_xy = np.linalg.norm(hips_w[..., :2] - ankle_w[..., :2], axis=-1)
    hip_dz = hips_w[..., 2] - pelvis_z_ref[:, None]
    cap = np.min(ankle_w[..., 2] + np.sqrt(np.maximum(LEG_REACH_M**2 - d_xy**2, 0.0)) - hip_dz, axis=1)
    radius = int(3.0 * sigma_s / dt + 0.5)
    deficit = maximum_filter1d(np.maximum(z_nom - cap, 0.0), 2 * radius + 1, mode="nearest")
    z = z_nom - gaussian_filter1d(deficit, sigma_s / dt, truncate=3.0, mode="nearest")
    vz = np.gradient(z, dt)
    z_out = z.copy()
    arcs = []
    for t_up, t_down in flights:
        dur = t_down - t_up
        z_up, z_down = np.interp(t_up, t_s, z), np.interp(t_down, t_s, z)
        v_up = (z_down - z_up + 0.5 * GRAVITY_MPS2 * dur**2) / dur
        m = (t_s >= t_up) & (t_s <= t_down)
        arc = z_up + v_up * (t_s[m] - t_up) - 0.5 * GRAVITY_MPS2 * (t_s[m] - t_up) ** 2
        drop = max(0.0, float(np.max(arc - cap[m], initial=0.0)))
        z_out[m] = arc - drop
        arcs.append((t_up, t_down, z_up - drop, v_up, z_down - drop, v_up - GRAVITY_MPS2 * dur))
    # supports between arcs: (start, z, v) of the landing before and (end, z, v) of the take-off after
    ends = [(-np.inf, None, None)] + [(a[1], a[4], a[5]) for a in arcs]
    starts = [(a[0], a[2], a[3]) for a in arcs] + [(np.inf, None, None)]
    for (t_a, za, va), (t_b, zb, vb) in zip(ends, starts):
        if np.isfinite(t_a) and np.isfinite(t_b) and t_b - t_a <= 2 * blend_s:
            m = (t_s > t_a) & (t_s < t_b)
            u, span = (t_s[m] - t_a) / (t_b - t_a), t_b - t_a
            dz_a, dv_a = za - np.interp(t_a, t_s, z), va - np.interp(t_a, t_s, vz)
            dz_b, dv_b = zb - np.interp(t_b, t_s, z), vb - np.interp(t_b, t_s, vz)
            z_out[m] = z[m] + _hermite(u, dz_a, dv_a * span, dz_b, dv_b * span)
            continue
        if np.isfinite(t_a):
            m = (t_s > t_a) & (t_s < t_a + blend_s)
            u = (t_s[m] - t_a) / blend_s
            dz, dv = za - np.interp(t_a, t_s, z), va - np.interp(t_a, t_s, vz)
            z_out[m] = z[m] + _hermite(u, dz, dv * blend_s, 0.0, 0.0)
        if np.isfinite(t_b):
            m = (t_s > t_b - blend_s) & (t_s < t_b)
            u = (t_s[m] - t_b + blend_s) / blend_s
            dz, dv = zb - np.interp(t_b, t_s, z), vb - np.interp(t_b, t_s, vz)
            z_out[m] = z[m] + _hermite(u, 0.0, 0.0, dz, dv * blend_s)
    return z_out
