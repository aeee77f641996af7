"""Whole-body recipes of the built-in motion library (:mod:`lwbc.motion.builtin`): standing
still, arm gestures (waves, raises, a clap), squats, a bow, a front kick and jumps.

All of them start from the relaxed stance of :func:`lwbc.motion.builtin_kit.standing_body` and
move from there through keyframes (:func:`~lwbc.motion.builtin_kit.key_track`); the feet stay on
their footholds except where a recipe lifts one (the kick) or both (the jumps).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from lwbc.motion.builtin_kit import (
    REST_HAND, REST_POLE, STILL_GAIT, Build, Holds, arm_track, from_sphere, key_track, outward, set_feet,
    standing_body, to_sphere,
)
from lwbc.motion.gait import Foothold, make_gait_cfg
from lwbc.motion.procedural import GRAVITY_MPS2, BodyInputs, quintic_hermite, window


def stand_still(t: np.ndarray) -> tuple[BodyInputs, Holds]:
    """Standing relaxed, with a slight sway of the pelvis."""
    b, holds = standing_body(t)
    env = window(t, 0.0, t[-1], 1.0)
    b.pelvis_pos_w[:, 1] += 0.004 * env * np.sin(2 * np.pi * 0.2 * t)
    b.pelvis_ypr[:, 1] += 0.01 * env * np.sin(2 * np.pi * 0.25 * t)
    set_feet(b, holds, STILL_GAIT)
    return b, holds


def _gesture(arms: tuple[int, ...], times: list[float], poses: list, poles: list,
             wiggle: Callable[[np.ndarray, int], np.ndarray] | None = None) -> Build:
    """Arm gesture on a standing body: keyframed arm poses (rest first and last) plus an oscillation."""
    def build(t: np.ndarray) -> tuple[BodyInputs, Holds]:
        b, holds = standing_body(t)
        hand, pole = arm_track(t, times, poses, poles)
        for side in arms:
            offset = 0.0 if wiggle is None else wiggle(t, side)
            b.hand_rel_c[:, side] = outward(hand + offset, side)
            b.elbow_pole_c[:, side] = outward(pole, side)
        set_feet(b, holds, STILL_GAIT)
        return b, holds
    return build


_WAVE_TIMES = [0.0, 0.8, 1.6, 4.6, 5.4, 6.2]
_WAVE_POSE, _WAVE_POLE = [0.10, 0.27, 0.22], [0.2, 1.0, -0.8]


def _wave_wiggle(t: np.ndarray, side: int) -> np.ndarray:
    """Hand swinging side to side about the elbow, dipping a little at the ends of each swing."""
    env, ph = window(t, 1.5, 4.7, 0.35), 2 * np.pi * 1.6 * (t - 1.6)
    return np.stack([np.zeros_like(t), 0.09 * env * np.sin(ph), -0.025 * env * np.sin(ph) ** 2], -1)


def wave(arms: tuple[int, ...]) -> Build:
    """Waving with the given arms (0 left, 1 right), the hand up beside the head."""
    rest = [REST_HAND, REST_HAND, _WAVE_POSE, _WAVE_POSE, REST_HAND, REST_HAND]
    poles = [REST_POLE, REST_POLE, _WAVE_POLE, _WAVE_POLE, REST_POLE, REST_POLE]
    return _gesture(arms, _WAVE_TIMES, rest, poles, _wave_wiggle)


def raise_arms(arms: tuple[int, ...]) -> Build:
    """Raising the given arms (0 left, 1 right) overhead through the front, and lowering them."""
    # Up through the front (shoulder flexion), not the side: the G1's shoulder abducts only to
    # 129 degrees, so a sideways path overhead would need the shoulder to swing round its limits.
    # the elbow stays in the plane of the raise: pointing back when hanging, down when the arm
    # is forward, forward when it is up (the shoulder only pitches; no twist to unwind)
    fwd, fwd_pole = [0.46, 0.11, 0.02], [0.0, 0.3, -1.0]
    up, up_pole = [0.10, 0.09, 0.47], [1.0, 0.3, 0.0]
    return _gesture(arms, [0.0, 0.8, 1.5, 2.1, 3.5, 4.1, 4.8, 5.6],
                    [REST_HAND, REST_HAND, fwd, up, up, fwd, REST_HAND, REST_HAND],
                    [REST_POLE, REST_POLE, fwd_pole, up_pole, up_pole, fwd_pole, REST_POLE, REST_POLE])


_CLAP_APART = [0.30, -0.015, -0.13]


def _clap_wiggle(t: np.ndarray, side: int) -> np.ndarray:
    """Hands swinging inwards until the wrists meet in front of the chest, twice a second."""
    meet = window(t, 1.6, 4.6, 0.25) * (0.5 - 0.5 * np.cos(2 * np.pi * 2.0 * (t - 1.6)))
    return np.stack([np.zeros_like(t), -0.15 * meet, np.zeros_like(t)], -1)


CLAP = _gesture((0, 1), [0.0, 0.8, 1.6, 4.6, 5.4, 6.2],
                [REST_HAND, REST_HAND, _CLAP_APART, _CLAP_APART, REST_HAND, REST_HAND],
                [REST_POLE, REST_POLE, [0.0, 1.0, -0.7], [0.0, 1.0, -0.7], REST_POLE, REST_POLE], _clap_wiggle)
"""Clapping in front of the chest."""


def squat(t: np.ndarray) -> tuple[BodyInputs, Holds]:
    """Two squats, arms reaching forward at the bottom."""
    b, holds = standing_body(t)
    q = key_track(t, [0.8, 2.0, 2.3, 3.5, 3.9, 5.1, 5.4, 6.6], [0, 1, 1, 0, 0, 1, 1, 0])
    b.pelvis_pos_w[:, 0] -= 0.10 * q
    b.pelvis_pos_w[:, 2] -= 0.25 * q
    b.pelvis_ypr[:, 1], b.head_pitch = 0.55 * q, -0.35 * q
    arms = from_sphere(to_sphere(REST_HAND) + q[:, None] * (to_sphere(np.array([0.47, 0.10, -0.05])) - to_sphere(REST_HAND)))
    for side in (0, 1):
        b.hand_rel_c[:, side] = outward(arms, side)
    set_feet(b, holds, STILL_GAIT)
    return b, holds


def bow(t: np.ndarray) -> tuple[BodyInputs, Holds]:
    """A bow from the hips and back up."""
    b, holds = standing_body(t)
    q = key_track(t, [0.8, 2.0, 3.0, 4.3], [0, 1, 1, 0])
    b.pelvis_pos_w[:, 0] -= 0.07 * q
    b.pelvis_pos_w[:, 2] -= 0.01 * q
    b.pelvis_ypr[:, 1], b.head_pitch = 0.8 * q, 0.15 * q
    set_feet(b, holds, STILL_GAIT)
    return b, holds


def kick(t: np.ndarray) -> tuple[BodyInputs, Holds]:
    """Right front kick: weight onto the left foot, chamber, extend to ~0.6 m, re-chamber, set down."""
    b, holds = standing_body(t)
    shift = key_track(t, [0.6, 1.5, 3.3, 4.2], [0, 1, 1, 0])
    b.pelvis_pos_w[:, 1] += 0.07 * shift
    right = holds[1]
    right[0].t_lift = 1.6
    right.append(Foothold(right[0].xy_w.copy(), 0.0, t_land=3.1))
    set_feet(b, holds, STILL_GAIT)
    key_t = [1.6, 1.65, 2.05, 2.4, 2.75, 3.05, 3.1]
    off = key_track(t, key_t, [[0, 0], [0, 0], [0.0, 0.20], [0.58, 0.42], [0.0, 0.18], [0, 0], [0, 0]])
    b.ankle_pos_w[:, 1, 0] += off[:, 0]
    b.ankle_pos_w[:, 1, 2] += off[:, 1]
    b.foot_pitch[:, 1] += key_track(t, key_t, [0, 0, 0.1, -0.2, 0.0, 0, 0])
    ext = key_track(t, key_t, [0, 0, 0, 1, 0, 0, 0])
    b.pelvis_ypr[:, 1] -= 0.12 * ext
    hand, _ = arm_track(t, [0.6, 1.5, 3.3, 4.2], [REST_HAND, [0.12, 0.22, -0.40], [0.12, 0.22, -0.40], REST_HAND],
                        [REST_POLE] * 4)
    for side in (0, 1):
        b.hand_rel_c[:, side] = outward(hand, side)
    return b, holds


def jump(t: np.ndarray) -> tuple[BodyInputs, Holds]:
    """Two counter-movement jumps of ~11 cm (the G1's): crouch, push off and land flat-footed (the
    whole sole stays the support polygon), arms swinging back in the crouch and up in the push.

    The pelvis height is one quintic per phase, joined with continuous velocity and acceleration;
    it leaves and meets the ground at the ballistic speed and at -g, as a body whose feet stop
    pushing does, so the flight arc that :func:`~lwbc.motion.gait.pelvis_height` inserts joins
    without a jolt.
    """
    b, holds = standing_body(t)
    flight_s, crouch_m, land_m, off_m = 0.34, 0.14, 0.11, -0.03
    # leaving the ground 3 cm below standing height keeps the knees bent: a straight leg has no
    # reach left for the ballistic arc to start from
    g = GRAVITY_MPS2
    v_up = 0.5 * g * flight_s
    z = np.zeros_like(t)
    arm_t, arm_v = [0.0], [REST_HAND]
    back, front = [-0.16, 0.08, -0.46], [0.30, 0.12, -0.10]
    for t0 in (0.9, 3.2):
        bottom, up = t0 + 0.5, t0 + 0.8
        down = up + flight_s
        air = (t > up) & (t < down)
        z[air] = off_m + v_up * (t[air] - up) - 0.5 * g * (t[air] - up) ** 2
        for a, c, s0, s1 in ((t0, bottom, (0.0, 0.0, 0.0), (-crouch_m, 0.0, 0.0)),
                             (bottom, up, (-crouch_m, 0.0, 0.0), (off_m, v_up, -g)),
                             (down, down + 0.25, (off_m, -v_up, -g), (-land_m, 0.0, 0.0)),
                             (down + 0.25, down + 0.8, (-land_m, 0.0, 0.0), (0.0, 0.0, 0.0))):
            m = (t >= a) & (t <= c)
            z[m] = quintic_hermite(t[m], a, c, s0, s1)
        arm_t += [t0, bottom, up + 0.05, down + 0.2, down + 0.8]
        arm_v += [REST_HAND, back, front, front, REST_HAND]
        for side in (0, 1):
            holds[side][-1].t_lift = up
            holds[side].append(Foothold(holds[side][0].xy_w.copy(), 0.0, down, np.inf, 0.0, 0.0, 0.12))
    b.pelvis_pos_w[:, 2] += z
    hand, pole = arm_track(t, arm_t, arm_v, [REST_POLE] * len(arm_t))
    for side in (0, 1):
        b.hand_rel_c[:, side], b.elbow_pole_c[:, side] = outward(hand, side), outward(pole, side)
    gait = make_gait_cfg(0.5, 0.3, 0.12, swing_delay=0.0)
    set_feet(b, holds, gait)
    return b, holds
