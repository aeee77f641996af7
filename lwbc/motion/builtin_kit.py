"""Shared pieces of the built-in motion recipes (:mod:`lwbc.motion.builtin`): the relaxed stance,
keyframe tracks and arm poses on a sphere about the shoulder.

A recipe builds :class:`~lwbc.motion.procedural.BodyInputs` and footholds on a fine time grid;
the locomotion recipes (:mod:`lwbc.motion.builtin_locomotion`) and the whole-body recipes
(:mod:`lwbc.motion.builtin_whole_body`) both start from :func:`standing_body` and set the feet
with :func:`set_feet`. Arm vectors are written with y pointing outward from the body, so one
pose serves both sides (:func:`outward`).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.interpolate import PchipInterpolator

from lwbc.motion.gait import Foothold, GaitCfg, foot_tracks, make_gait_cfg, standing_footholds
from lwbc.motion.procedural import SIDES, STAND_PELVIS_Z_M, BodyInputs

REST_HAND = np.array([0.0496, 0.075, -0.493])
"""Relaxed hand (wrist) position relative to the shoulder in the chest frame, y outward."""
REST_POLE = np.array([-1.0, 0.4, -0.1])
"""Relaxed elbow direction hint (backward and out), y outward."""

Holds = list[list[Foothold]]
Build = Callable[[np.ndarray], tuple[BodyInputs, Holds]]
"""A recipe: body inputs and footholds on a fine time grid."""

STILL_GAIT = make_gait_cfg(0.5, 0.3, 0.0)
"""Foot timing of the recipes that stand in place (their feet do not step)."""


def outward(v: np.ndarray, side: int) -> np.ndarray:
    """Turn (x, outward, z) vectors into chest-frame (x, y, z) for a side."""
    return v * np.array([1.0, SIDES[side], 1.0])


def key_track(t: np.ndarray, times: list[float], values: list) -> np.ndarray:
    """Monotone C1 keyframe track (no overshoot; flat keys give zero velocity), held past the ends."""
    vals = np.asarray(values, dtype=float)
    # a repeated key beyond each end makes the end keys flat, so the track starts and stops at rest
    f = PchipInterpolator(np.r_[times[0] - 1.0, times, times[-1] + 1.0], np.concatenate([vals[:1], vals, vals[-1:]]), axis=0)
    return f(np.clip(t, times[0], times[-1]))


def to_sphere(hand: np.ndarray) -> np.ndarray:
    """(elevation, azimuth, distance) of a hand offset, for interpolating arm poses on a sphere."""
    d = float(np.linalg.norm(hand))
    return np.array([np.arcsin(hand[2] / d), np.arctan2(hand[1], hand[0]), d])


def from_sphere(s: np.ndarray) -> np.ndarray:
    """Hand offsets (..., 3) from (elevation, azimuth, distance) triples (..., 3)."""
    el, az, d = s[..., 0], s[..., 1], s[..., 2]
    return np.stack([d * np.cos(el) * np.cos(az), d * np.cos(el) * np.sin(az), d * np.sin(el)], -1)


def arm_track(t: np.ndarray, times: list[float], hands: list, poles: list) -> tuple[np.ndarray, np.ndarray]:
    """Hand (T, 3) and elbow pole (T, 3) tracks, outward-y, through keyframed arm poses."""
    return from_sphere(key_track(t, times, [to_sphere(np.asarray(h)) for h in hands])), key_track(t, times, poles)


def standing_body(t: np.ndarray) -> tuple[BodyInputs, Holds]:
    """A relaxed stance at the origin facing +x, arms hanging."""
    n = t.shape[0]
    holds = standing_footholds(np.zeros(2), 0.0)
    b = BodyInputs(
        t_s=t, pelvis_pos_w=np.tile([0.0, 0.0, STAND_PELVIS_Z_M], (n, 1)), pelvis_ypr=np.zeros((n, 3)),
        spine_rotvec=np.zeros((n, 3)), head_pitch=np.zeros(n), ankle_pos_w=np.zeros((n, 2, 3)),
        foot_yaw=np.zeros((n, 2)), foot_pitch=np.zeros((n, 2)),
        hand_rel_c=np.stack([np.tile(outward(REST_HAND, s), (n, 1)) for s in (0, 1)], 1),
        elbow_pole_c=np.stack([np.tile(outward(REST_POLE, s), (n, 1)) for s in (0, 1)], 1))
    return b, holds


def set_feet(b: BodyInputs, holds: Holds, gait: GaitCfg) -> None:
    """Fill the ankle tracks and foot angles of ``b`` from its footholds (in place)."""
    b.ankle_pos_w, b.foot_yaw, b.foot_pitch = foot_tracks(holds, b.t_s, gait)
