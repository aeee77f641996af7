"""Kinematic building blocks of the built-in motion library.

A rigid human skeleton driven by continuous-time inputs (pelvis pose, spine bend, foot poses,
hand targets) and analytic two-link IK for the limbs. Footstep plans, foot trajectories and the
pelvis height that drive the legs live in :mod:`lwbc.motion.gait`; the centre-of-mass plan that
keeps the zero-moment point over the feet lives in :mod:`lwbc.motion.balance`.

The library exists to be performed by the G1, so the skeleton's lower body has the G1's
proportions scaled up by ``1 / G1_SCALE`` (legs 0.78 m): the hip width, the thigh-to-shin ratio,
the ankle height and the sole's heel and toe. Retargeting scales limbs bone by bone and roots the
legs at the G1's own hips (:mod:`lwbc.motion.scaling`), so with these proportions every foot
target is exactly ``G1_SCALE`` times this skeleton's foot: footholds, stance width, sole contact
and the support polygon planned here are the G1's. The upper body keeps human (SMPL-neutral-like)
proportions; retargeting keeps its limb directions, not lengths.

Skeleton in metres, canonical frame (x forward, y left, z up). Offsets are from the parent joint,
in the parent's frame, left side shown (the right side mirrors y):

============  ============  =====================================================
joint         parent        offset or bone length
============  ============  =====================================================
left_hip      pelvis        (0, 0.1499, -0.09): the G1's hip width
left_knee     left_hip      thigh 0.3939
left_ankle    left_knee     shin 0.3861; the ankle is 0.0677 above a flat sole
left_foot     left_ankle    (0.15, 0, -0.0477): the toe joint, 0.02 above the floor
spine1        pelvis        (0, 0, 0.11): above the hips, so retargeting's pelvis frame is the pelvis'
spine2        spine1        (0.02, 0, 0.135)
spine3        spine2        (0, 0, 0.055)
neck          spine3        (-0.02, 0, 0.215)
head          neck          (0.05, 0, 0.09); the crown is ~0.15 above it
left_collar   spine3        (-0.01, 0.07, 0.12)
left_shoulder left_collar   (-0.01, 0.12, 0.04): shoulders 0.38 m apart
left_elbow    left_shoulder upper arm 0.26
left_wrist    left_elbow    forearm 0.25
============  ============  =====================================================

Standing, the knees are bent about 17 degrees (the G1's home stance) and the ankles are a little
inside the hips. Foot soles are modelled by two points in the foot frame, the G1 sole's heel and toe
ends, which pivot during heel strike and push-off so stance feet never slide.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np
from scipy.interpolate import interp1d
from scipy.spatial.transform import Rotation

G1_LEG_M = 0.6061
"""The G1's hip-to-ankle length (thigh 0.3061 + shin 0.3000, measured on the model)."""
G1_SCALE = G1_LEG_M / 0.78
"""Robot over skeleton length: retargeting scales this skeleton's root trajectory by it."""
THIGH_M = 0.30614 / G1_SCALE
SHIN_M = 0.30001 / G1_SCALE
UPPER_ARM_M = 0.26
FOREARM_M = 0.25
ANKLE_HEIGHT_M = 0.0526 / G1_SCALE
"""Ankle (pitch axis) above the bottom of the G1's sole capsules."""
STANCE_HALF_WIDTH_M = 0.097 / G1_SCALE
"""Lateral distance of each ankle from the body midline, standing and stepping: 2 cm inside the
G1's hips (its home stance has them under the hips), so the centre of mass sways less from foot
to foot."""
LEG_REACH_M = 0.985 * (THIGH_M + SHIN_M)
"""Longest hip-ankle distance used, short of full extension so the knee always keeps a bend."""
STAND_LEG_M = 0.768
GRAVITY_MPS2 = 9.81 / G1_SCALE
"""Gravity in the skeleton's units. Retargeting scales lengths by ``G1_SCALE`` and keeps time, so
for the G1 to move under 9.81 m/s^2 (dynamically similar: the same ZMP relative to its feet, the
same ballistic flight) the skeleton moves under 9.81 / G1_SCALE."""

HIP_OFFSET = np.array([0.0, 0.116452 / G1_SCALE, -0.09])
SPINE_OFFSETS = (np.array([0.0, 0.0, 0.11]), np.array([0.02, 0.0, 0.135]), np.array([0.0, 0.0, 0.055]))
NECK_OFFSET = np.array([-0.02, 0.0, 0.215])
HEAD_OFFSET = np.array([0.05, 0.0, 0.09])
COLLAR_OFFSET = np.array([-0.01, 0.07, 0.12])
SHOULDER_OFFSET = np.array([-0.01, 0.12, 0.04])
TOE_OFFSET_F = np.array([0.15, 0.0, 0.02 - ANKLE_HEIGHT_M])
TOE_SOLE_F = np.array([0.132 / G1_SCALE, 0.0, -ANKLE_HEIGHT_M])
HEEL_SOLE_F = np.array([-0.054 / G1_SCALE, 0.0, -ANKLE_HEIGHT_M])
FOOT_CENTRE_X_M = 0.5 * (TOE_SOLE_F[0] + HEEL_SOLE_F[0])
"""Middle of the sole, ahead of the ankle: where a standing body keeps its centre of mass, so feet
are placed this far behind the body path (a body turning on the spot turns about its centre)."""
SOLE_HALF_WIDTH_M = 0.018 / G1_SCALE
"""Half-width of the G1 sole's support polygon along most of its length (capsule ends)."""
SIDES = (1.0, -1.0)
"""Sign of +y for side index 0 (left) and 1 (right)."""

STAND_PELVIS_Z_M = float(ANKLE_HEIGHT_M - HIP_OFFSET[2] + np.sqrt(
    STAND_LEG_M**2 - (STANCE_HALF_WIDTH_M - HIP_OFFSET[1]) ** 2 - HIP_OFFSET[0] ** 2))


def smootherstep(x: np.ndarray | float) -> np.ndarray:
    """Quintic 0→1 ramp with zero velocity and acceleration at both ends (input clipped to [0, 1])."""
    x = np.clip(x, 0.0, 1.0)
    return x * x * x * (x * (6.0 * x - 15.0) + 10.0)


def plateau_step(x: np.ndarray | float, ramp: float = 0.3) -> np.ndarray:
    """0 -> 1 ramp whose speed rises smoothly (a cubic) over the first ``ramp`` of the interval,
    holds, and falls symmetrically: zero velocity and acceleration at both ends like
    :func:`smootherstep`, with a peak speed of 1 / (1 - ramp) instead of 1.875 (input clipped)."""
    x = np.clip(np.asarray(x, dtype=float), 0.0, 1.0)
    peak = 1.0 / (1.0 - ramp)

    def rise(u: np.ndarray) -> np.ndarray:
        v = np.clip(u / ramp, 0.0, 1.0)
        return peak * ramp * (v**3 - 0.5 * v**4) + peak * np.maximum(u - ramp, 0.0)

    return np.where(x <= 0.5, rise(x), 1.0 - rise(1.0 - x))


def quintic_hermite(t: np.ndarray, t0: float, t1: float, start: tuple[float, float, float],
                    end: tuple[float, float, float]) -> np.ndarray:
    """The quintic through (position, velocity, acceleration) ``start`` at t0 and ``end`` at t1,
    evaluated at ``t`` (clipped to [t0, t1])."""
    span = t1 - t0
    u = np.clip((np.asarray(t, dtype=float) - t0) / span, 0.0, 1.0)
    (p0, v0, a0), (p1, v1, a1) = start, end
    v0, v1, a0, a1 = v0 * span, v1 * span, a0 * span**2, a1 * span**2
    c3 = 10 * (p1 - p0) - 6 * v0 - 4 * v1 - 1.5 * a0 + 0.5 * a1
    c4 = -15 * (p1 - p0) + 8 * v0 + 7 * v1 + 1.5 * a0 - a1
    c5 = 6 * (p1 - p0) - 3 * v0 - 3 * v1 - 0.5 * a0 + 0.5 * a1
    return p0 + v0 * u + 0.5 * a0 * u**2 + c3 * u**3 + c4 * u**4 + c5 * u**5


def window(t: np.ndarray, t_on: float, t_off: float, ramp_s: float) -> np.ndarray:
    """1 between t_on + ramp and t_off - ramp, 0 outside [t_on, t_off], smooth ramps in between."""
    return smootherstep((t - t_on) / ramp_s) * smootherstep((t_off - t) / ramp_s)


def rot_zy(yaw: np.ndarray, pitch: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotations Rz(yaw) @ Ry(pitch); positive pitch tips the x axis (toes) down."""
    yaw, pitch = np.broadcast_arrays(np.asarray(yaw, dtype=float), np.asarray(pitch, dtype=float))
    cz, sz, cy, sy = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch)
    out = np.zeros(yaw.shape + (3, 3))  # filled in place: stacking nine arrays costs more
    out[..., 0, 0], out[..., 0, 1], out[..., 0, 2] = cz * cy, -sz, cz * sy
    out[..., 1, 0], out[..., 1, 1], out[..., 1, 2] = sz * cy, cz, sz * sy
    out[..., 2, 0], out[..., 2, 2] = -sy, cy
    return out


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

    def resample(self, t_s: np.ndarray) -> BodyInputs:
        """Linearly interpolate every input onto ``t_s`` (inside the original time span)."""
        vals = {f.name: interp1d(self.t_s, getattr(self, f.name), axis=0, assume_sorted=True)(t_s)
                for f in fields(self) if f.name != "t_s"}
        return BodyInputs(t_s=t_s, **vals)


def pelvis_rotations(ypr: np.ndarray) -> np.ndarray:
    """(T, 3, 3) pelvis rotations Rz(yaw) @ Ry(pitch) @ Rx(roll) from (T, 3) angles."""
    c, s = np.cos(ypr[:, 2]), np.sin(ypr[:, 2])
    rx = np.zeros(c.shape + (3, 3))
    rx[:, 0, 0], rx[:, 1, 1], rx[:, 1, 2], rx[:, 2, 1], rx[:, 2, 2] = 1.0, c, -s, s, c
    return rot_zy(ypr[:, 0], ypr[:, 1]) @ rx


def hip_positions(pelvis_pos_w: np.ndarray, rot_pelvis: np.ndarray) -> np.ndarray:
    """(T, 2, 3) hip joint positions (left, right)."""
    return np.stack([pelvis_pos_w + rot_pelvis @ (HIP_OFFSET * [1.0, s, 1.0]) for s in SIDES], 1)


def mat_vec(rot: np.ndarray, vec: np.ndarray) -> np.ndarray:
    """Per-frame rotations (T, 3, 3) applied to one vector (3,) or to per-frame vectors (..., T, 3)."""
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
        j[:, idx] = parent + mat_vec(rot, off)
        parent, rot = j[:, idx], rot @ r_bend
    r_chest = rot
    j[:, 12] = j[:, 9] + mat_vec(r_chest, NECK_OFFSET)
    j[:, 15] = j[:, 12] + mat_vec(r_chest @ rot_zy(np.zeros(n), b.head_pitch), HEAD_OFFSET)
    for side, sign in enumerate(SIDES):
        flip = np.array([1.0, sign, 1.0])
        collar = j[:, 9] + mat_vec(r_chest, COLLAR_OFFSET * flip)
        shoulder = collar + mat_vec(r_chest, SHOULDER_OFFSET * flip)
        elbow, wrist = two_link_ik(shoulder, shoulder + mat_vec(r_chest, b.hand_rel_c[:, side]),
                                   mat_vec(r_chest, b.elbow_pole_c[:, side]), UPPER_ARM_M, FOREARM_M)
        for name, pos in (("collar", collar), ("shoulder", shoulder), ("elbow", elbow), ("wrist", wrist)):
            j[:, _JOINT[("left_", "right_")[side] + name]] = pos
    _set_legs(j, b, rp)
    return j


def _set_legs(j: np.ndarray, b: BodyInputs, rot_pelvis: np.ndarray) -> None:
    """Hips, knees, ankles and toes of ``j`` (in place) from the pelvis pose and the feet."""
    n = b.t_s.shape[0]
    hips = hip_positions(b.pelvis_pos_w, rot_pelvis)
    up = np.array([0.0, 0.0, 1.0])
    pelvis_fwd = np.concatenate([heading_axes(b.pelvis_ypr[:, 0])[0], np.zeros((n, 1))], -1)
    for side in (0, 1):
        rf = rot_zy(b.foot_yaw[:, side], b.foot_pitch[:, side])
        foot_fwd = np.concatenate([heading_axes(b.foot_yaw[:, side])[0], np.zeros((n, 1))], -1)
        knee, ankle = two_link_ik(hips[:, side], b.ankle_pos_w[:, side],
                                  foot_fwd + pelvis_fwd + 0.6 * up, THIGH_M, SHIN_M)
        for name, pos in (("hip", hips[:, side]), ("knee", knee), ("ankle", ankle),
                          ("foot", ankle + mat_vec(rf, TOE_OFFSET_F))):
            j[:, _JOINT[("left_", "right_")[side] + name]] = pos


def move_pelvis(joints_w: np.ndarray, b: BodyInputs, old_pelvis_w: np.ndarray) -> np.ndarray:
    """The joints of :func:`assemble_joints` after the pelvis moved from ``old_pelvis_w`` (T, 3) to
    ``b.pelvis_pos_w`` (orientations and every other input unchanged): the upper body translates
    with it and only the legs are solved again (a cheap update, exact)."""
    out = joints_w + (b.pelvis_pos_w - old_pelvis_w)[:, None, :]
    _set_legs(out, b, pelvis_rotations(b.pelvis_ypr))
    return out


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
