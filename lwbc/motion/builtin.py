"""The built-in captioned motion library: deterministic procedural human motions, no data files.

Each recipe drives the rigid skeleton of :mod:`lwbc.motion.procedural` with continuous-time
inputs on a 1 kHz grid (footstep plans, keyframed gestures), which are then sampled at the
requested frame rate, so a motion is the same at any fps. Left/right variants are exact mirror
images of their right/left recipe. Every motion starts and ends in a relaxed standing pose.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import PchipInterpolator
from scipy.ndimage import gaussian_filter1d

from lwbc.errors import LwbcError
from lwbc.motion.balance import balance_pelvis
from lwbc.motion.gait import (
    WALK_HALF_WIDTH_M, Foothold, GaitCfg, Path, contact_loads, flight_intervals, foot_tracks, make_gait_cfg, make_path,
    make_run_gait_cfg, make_walk_gait_cfg, pelvis_height, plan_footholds, standing_footholds,
)
from lwbc.motion.procedural import (
    GRAVITY_MPS2, SIDES, STAND_PELVIS_Z_M, BodyInputs, assemble_joints, heading_axes, hip_positions,
    pelvis_rotations, quintic_hermite, smootherstep, window,
)
from lwbc.motion.skeleton import HumanMotion, mirror_human_joints

GENERATOR_VERSION = 2
FINE_RATE_HZ = 500.0
REST_HAND = np.array([0.0496, 0.075, -0.493])
"""Relaxed hand (wrist) position relative to the shoulder in the chest frame, y outward."""
REST_POLE = np.array([-1.0, 0.4, -0.1])
"""Relaxed elbow direction hint (backward and out), y outward."""

Holds = list[list[Foothold]]
Build = Callable[[np.ndarray], tuple[BodyInputs, Holds]]
"""A recipe: body inputs and footholds on a fine time grid."""


@dataclass(frozen=True)
class _Recipe:
    name: str
    captions: tuple[str, ...]
    difficulty: str
    duration_s: float
    build: Build


# ---------------------------------------------------------------- shared pieces

def _out(v: np.ndarray, side: int) -> np.ndarray:
    """Turn (x, outward, z) vectors into chest-frame (x, y, z) for a side."""
    return v * np.array([1.0, SIDES[side], 1.0])


def _keys(t: np.ndarray, times: list[float], values: list) -> np.ndarray:
    """Monotone C1 keyframe track (no overshoot; flat keys give zero velocity), held past the ends."""
    vals = np.asarray(values, dtype=float)
    # a repeated key beyond each end makes the end keys flat, so the track starts and stops at rest
    f = PchipInterpolator(np.r_[times[0] - 1.0, times, times[-1] + 1.0], np.concatenate([vals[:1], vals, vals[-1:]]), axis=0)
    return f(np.clip(t, times[0], times[-1]))


def _sph(hand: np.ndarray) -> np.ndarray:
    """(elevation, azimuth, distance) of a hand offset, for interpolating arm poses on a sphere."""
    d = float(np.linalg.norm(hand))
    return np.array([np.arcsin(hand[2] / d), np.arctan2(hand[1], hand[0]), d])


def _from_sph(s: np.ndarray) -> np.ndarray:
    el, az, d = s[..., 0], s[..., 1], s[..., 2]
    return np.stack([d * np.cos(el) * np.cos(az), d * np.cos(el) * np.sin(az), d * np.sin(el)], -1)


def _arm_track(t: np.ndarray, times: list[float], hands: list, poles: list) -> tuple[np.ndarray, np.ndarray]:
    """Hand (T, 3) and elbow pole (T, 3) tracks, outward-y, through keyframed arm poses."""
    return _from_sph(_keys(t, times, [_sph(np.asarray(h)) for h in hands])), _keys(t, times, poles)


def _standing(t: np.ndarray) -> tuple[BodyInputs, Holds]:
    """A relaxed stance at the origin facing +x, arms hanging."""
    n = t.shape[0]
    holds = standing_footholds(np.zeros(2), 0.0)
    b = BodyInputs(
        t_s=t, pelvis_pos_w=np.tile([0.0, 0.0, STAND_PELVIS_Z_M], (n, 1)), pelvis_ypr=np.zeros((n, 3)),
        spine_rotvec=np.zeros((n, 3)), head_pitch=np.zeros(n), ankle_pos_w=np.zeros((n, 2, 3)),
        foot_yaw=np.zeros((n, 2)), foot_pitch=np.zeros((n, 2)),
        hand_rel_c=np.stack([np.tile(_out(REST_HAND, s), (n, 1)) for s in (0, 1)], 1),
        elbow_pole_c=np.stack([np.tile(_out(REST_POLE, s), (n, 1)) for s in (0, 1)], 1))
    return b, holds


_STILL_GAIT = make_gait_cfg(0.5, 0.3, 0.0)


def _set_feet(b: BodyInputs, holds: Holds, gait: GaitCfg) -> None:
    b.ankle_pos_w, b.foot_yaw, b.foot_pitch = foot_tracks(holds, b.t_s, gait)


def _locomotion(t: np.ndarray, path: Path, gait: GaitCfg,
                segments: list[tuple[int, float, float]]) -> tuple[BodyInputs, Holds]:
    """Walking/running body: footstep plan, pelvis sway and rotation, torso lean, arm swing."""
    b, _ = _standing(t)
    holds = plan_footholds(path, gait, segments)
    _set_feet(b, holds, gait)
    speed = np.linalg.norm(path.vel_h, axis=1)
    fwd = heading_axes(path.yaw)[0]
    # fore-aft foot separation drives the counter-rotation of pelvis, chest and arms
    delta = np.sum((b.ankle_pos_w[:, 0, :2] - b.ankle_pos_w[:, 1, :2]) * fwd, -1)
    # a first guess only: the balance stage replaces the horizontal pelvis path (sway included)
    b.pelvis_pos_w[:, :2] = path.xy_w
    # Stepping, the knees bend more (the legs then reach a step without the pelvis dropping, so the
    # height stays nearly constant, as in the G1's own gait); it dips a little while both feet
    # carry the body, more when running.
    both = gaussian_filter1d(np.prod(contact_loads(t, holds), axis=1), 0.06 / (t[1] - t[0]), mode="nearest")
    lifts = [h.t_lift for plan in holds for h in plan if np.isfinite(h.t_lift)]
    lands = [h.t_land for plan in holds for h in plan if np.isfinite(h.t_land)]
    # the crouch is complete by the first lift-off and starts from rest (never before the clip)
    on = max(min(lifts) - 0.7, 0.0) if lifts else 0.0
    stepping = window(t, on, max(lands) + 0.7, min(0.6, min(lifts) - on)) if lifts and lands else np.zeros_like(t)
    run = smootherstep((speed - 1.6) / 0.8)
    crouch = 0.04 * stepping + 0.045 * np.minimum(speed, 1.6)
    b.pelvis_pos_w[:, 2] = STAND_PELVIS_Z_M - crouch - (0.012 + 0.02 * run) * both * stepping
    b.pelvis_ypr[:, 0] = path.yaw - 0.12 * delta
    lean = 0.07 * path.vel_h[:, 0]
    # the G1's waist only yaws: lean comes from the pelvis, the chest only counter-rotates
    b.pelvis_ypr[:, 1], b.spine_rotvec[:, 2], b.head_pitch = lean, 0.18 * delta, -0.7 * lean
    # arms hang from the relaxed pose when walking and bend ~90 degrees, hands forward, when running
    rest_r, rest_phase = np.hypot(REST_HAND[0], REST_HAND[2]), np.arctan2(REST_HAND[0], -REST_HAND[2])
    radius, phase0 = rest_r + run * (0.37 - rest_r), rest_phase + run * (0.75 - rest_phase)
    out = REST_HAND[1] + 0.01 * run
    for side in (0, 1):
        phi = -SIDES[side] * 0.55 * delta
        r = radius - 0.25 * np.maximum(phi, 0.0) ** 2
        b.hand_rel_c[:, side] = np.stack([r * np.sin(phi + phase0), SIDES[side] * out,
                                          -r * np.cos(phi + phase0)], -1)
    return b, holds


def _path(t: np.ndarray, v_fwd: np.ndarray | float = 0.0, v_lat: np.ndarray | float = 0.0,
          yaw: np.ndarray | float = 0.0) -> Path:
    def full(x: np.ndarray | float) -> np.ndarray:
        return np.broadcast_to(np.asarray(x, dtype=float), t.shape)
    return make_path(t, np.stack([full(v_fwd), full(v_lat)], -1), full(yaw).copy())


# ---------------------------------------------------------------- locomotion recipes

def _walk(speed_mps: float, t_off: float, ramp_s: float) -> Build:
    def build(t: np.ndarray) -> tuple[BodyInputs, Holds]:
        path = _path(t, v_fwd=speed_mps * window(t, 0.8, t_off, ramp_s))
        return _locomotion(t, path, make_walk_gait_cfg(), [(1, 0.8, t_off)])
    return build


def _run(t: np.ndarray) -> tuple[BodyInputs, Holds]:
    path = _path(t, v_fwd=1.75 * window(t, 0.8, 6.0, 1.6))
    return _locomotion(t, path, make_run_gait_cfg(), [(1, 0.8, 6.0)])


def _side_step(t: np.ndarray) -> tuple[BodyInputs, Holds]:
    path = _path(t, v_lat=0.33 * window(t, 0.8, 5.8, 0.8))
    return _locomotion(t, path, make_gait_cfg(0.45, 0.30, 0.05, WALK_HALF_WIDTH_M), [(0, 0.8, 5.8)])


def _shuffle(t: np.ndarray) -> tuple[BodyInputs, Holds]:
    v = 0.35 * (window(t, 0.6, 3.2, 0.6) - window(t, 4.0, 6.6, 0.6))
    gait = make_gait_cfg(0.40, 0.26, 0.04, WALK_HALF_WIDTH_M)
    return _locomotion(t, _path(t, v_lat=v), gait, [(0, 0.6, 3.2), (1, 4.0, 6.6)])


def _turn(angle_rad: float, t_end: float) -> Build:
    def build(t: np.ndarray) -> tuple[BodyInputs, Holds]:
        path = _path(t, yaw=angle_rad * smootherstep((t - 0.8) / (t_end - 0.8)))
        return _locomotion(t, path, make_gait_cfg(0.55, 0.40, 0.05, WALK_HALF_WIDTH_M), [(0, 0.8, t_end)])
    return build


def _walk_turn(t: np.ndarray) -> tuple[BodyInputs, Holds]:
    path = _path(t, v_fwd=1.0 * window(t, 0.8, 6.2, 1.2), yaw=0.5 * np.pi * smootherstep((t - 2.0) / 3.4))
    return _locomotion(t, path, make_walk_gait_cfg(), [(1, 0.8, 6.2)])


def _step_in_place(t: np.ndarray) -> tuple[BodyInputs, Holds]:
    return _locomotion(t, _path(t), make_gait_cfg(0.55, 0.38, 0.10, WALK_HALF_WIDTH_M), [(1, 0.8, 5.0)])


# ---------------------------------------------------------------- whole-body recipes

def _stand_still(t: np.ndarray) -> tuple[BodyInputs, Holds]:
    b, holds = _standing(t)
    env = window(t, 0.0, t[-1], 1.0)
    b.pelvis_pos_w[:, 1] += 0.004 * env * np.sin(2 * np.pi * 0.2 * t)
    b.pelvis_ypr[:, 1] += 0.01 * env * np.sin(2 * np.pi * 0.25 * t)
    _set_feet(b, holds, _STILL_GAIT)
    return b, holds


def _gesture(arms: tuple[int, ...], times: list[float], poses: list, poles: list,
             wiggle: Callable[[np.ndarray, int], np.ndarray] | None = None) -> Build:
    """Arm gesture on a standing body: keyframed arm poses (rest first and last) plus an oscillation."""
    def build(t: np.ndarray) -> tuple[BodyInputs, Holds]:
        b, holds = _standing(t)
        hand, pole = _arm_track(t, times, poses, poles)
        for side in arms:
            offset = 0.0 if wiggle is None else wiggle(t, side)
            b.hand_rel_c[:, side] = _out(hand + offset, side)
            b.elbow_pole_c[:, side] = _out(pole, side)
        _set_feet(b, holds, _STILL_GAIT)
        return b, holds
    return build


_WAVE_TIMES = [0.0, 0.8, 1.6, 4.6, 5.4, 6.2]
_WAVE_POSE, _WAVE_POLE = [0.10, 0.27, 0.22], [0.2, 1.0, -0.8]


def _wave_wiggle(t: np.ndarray, side: int) -> np.ndarray:
    """Hand swinging side to side about the elbow, dipping a little at the ends of each swing."""
    env, ph = window(t, 1.5, 4.7, 0.35), 2 * np.pi * 1.6 * (t - 1.6)
    return np.stack([np.zeros_like(t), 0.09 * env * np.sin(ph), -0.025 * env * np.sin(ph) ** 2], -1)


def _wave(arms: tuple[int, ...]) -> Build:
    rest = [REST_HAND, REST_HAND, _WAVE_POSE, _WAVE_POSE, REST_HAND, REST_HAND]
    poles = [REST_POLE, REST_POLE, _WAVE_POLE, _WAVE_POLE, REST_POLE, REST_POLE]
    return _gesture(arms, _WAVE_TIMES, rest, poles, _wave_wiggle)


def _raise(arms: tuple[int, ...]) -> Build:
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


_CLAP = _gesture((0, 1), [0.0, 0.8, 1.6, 4.6, 5.4, 6.2],
                 [REST_HAND, REST_HAND, _CLAP_APART, _CLAP_APART, REST_HAND, REST_HAND],
                 [REST_POLE, REST_POLE, [0.0, 1.0, -0.7], [0.0, 1.0, -0.7], REST_POLE, REST_POLE], _clap_wiggle)


def _squat(t: np.ndarray) -> tuple[BodyInputs, Holds]:
    b, holds = _standing(t)
    q = _keys(t, [0.8, 2.0, 2.3, 3.5, 3.9, 5.1, 5.4, 6.6], [0, 1, 1, 0, 0, 1, 1, 0])
    b.pelvis_pos_w[:, 0] -= 0.10 * q
    b.pelvis_pos_w[:, 2] -= 0.25 * q
    b.pelvis_ypr[:, 1], b.head_pitch = 0.55 * q, -0.35 * q
    arms = _from_sph(_sph(REST_HAND) + q[:, None] * (_sph(np.array([0.47, 0.10, -0.05])) - _sph(REST_HAND)))
    for side in (0, 1):
        b.hand_rel_c[:, side] = _out(arms, side)
    _set_feet(b, holds, _STILL_GAIT)
    return b, holds


def _bow(t: np.ndarray) -> tuple[BodyInputs, Holds]:
    b, holds = _standing(t)
    q = _keys(t, [0.8, 2.0, 3.0, 4.3], [0, 1, 1, 0])
    b.pelvis_pos_w[:, 0] -= 0.07 * q
    b.pelvis_pos_w[:, 2] -= 0.01 * q
    b.pelvis_ypr[:, 1], b.head_pitch = 0.8 * q, 0.15 * q
    _set_feet(b, holds, _STILL_GAIT)
    return b, holds


def _kick(t: np.ndarray) -> tuple[BodyInputs, Holds]:
    """Right front kick: weight onto the left foot, chamber, extend to ~0.6 m, re-chamber, set down."""
    b, holds = _standing(t)
    shift = _keys(t, [0.6, 1.5, 3.3, 4.2], [0, 1, 1, 0])
    b.pelvis_pos_w[:, 1] += 0.07 * shift
    right = holds[1]
    right[0].t_lift = 1.6
    right.append(Foothold(right[0].xy_w.copy(), 0.0, t_land=3.1))
    _set_feet(b, holds, _STILL_GAIT)
    key_t = [1.6, 1.65, 2.05, 2.4, 2.75, 3.05, 3.1]
    off = _keys(t, key_t, [[0, 0], [0, 0], [0.0, 0.20], [0.58, 0.42], [0.0, 0.18], [0, 0], [0, 0]])
    b.ankle_pos_w[:, 1, 0] += off[:, 0]
    b.ankle_pos_w[:, 1, 2] += off[:, 1]
    b.foot_pitch[:, 1] += _keys(t, key_t, [0, 0, 0.1, -0.2, 0.0, 0, 0])
    ext = _keys(t, key_t, [0, 0, 0, 1, 0, 0, 0])
    b.pelvis_ypr[:, 1] -= 0.12 * ext
    hand, _ = _arm_track(t, [0.6, 1.5, 3.3, 4.2], [REST_HAND, [0.12, 0.22, -0.40], [0.12, 0.22, -0.40], REST_HAND],
                         [REST_POLE] * 4)
    for side in (0, 1):
        b.hand_rel_c[:, side] = _out(hand, side)
    return b, holds


def _jump(t: np.ndarray) -> tuple[BodyInputs, Holds]:
    """Two counter-movement jumps of ~11 cm (the G1's): crouch, push off and land flat-footed (the
    whole sole stays the support polygon), arms swinging back in the crouch and up in the push.

    The pelvis height is one quintic per phase, joined with continuous velocity and acceleration;
    it leaves and meets the ground at the ballistic speed and at -g, as a body whose feet stop
    pushing does, so the flight arc that :func:`pelvis_height` inserts joins without a jolt.
    """
    b, holds = _standing(t)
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
    hand, pole = _arm_track(t, arm_t, arm_v, [REST_POLE] * len(arm_t))
    for side in (0, 1):
        b.hand_rel_c[:, side], b.elbow_pole_c[:, side] = _out(hand, side), _out(pole, side)
    gait = make_gait_cfg(0.5, 0.3, 0.12, swing_delay=0.0)
    _set_feet(b, holds, gait)
    return b, holds


# ---------------------------------------------------------------- catalogue

_RECIPES: tuple[_Recipe, ...] = (
    _Recipe("stand_still", ("a person stands still", "someone stands in place and waits",
                            "a person is standing relaxed without moving"), "easy", 5.0, _stand_still),
    _Recipe("walk_forward_slow", ("a person walks forward slowly", "someone strolls ahead at a leisurely pace",
                                  "a person takes slow steps forward"), "easy", 8.0, _walk(0.6, 6.6, 1.0)),
    _Recipe("walk_forward", ("a person walks forward", "someone walks straight ahead at a normal pace",
                             "a person walks forward a few steps and stops"), "easy", 7.0, _walk(1.1, 5.6, 1.2)),
    _Recipe("walk_forward_brisk", ("a person walks forward briskly", "someone walks quickly straight ahead",
                                   "a person walks fast in a hurry"), "hard", 7.0, _walk(1.36, 5.6, 1.4)),
    _Recipe("walk_backward", ("a person walks backward", "someone steps backwards slowly",
                              "a person walks back a few steps"), "easy", 7.0, _walk(-0.5, 5.6, 1.0)),
    _Recipe("walk_then_stop", ("a person walks forward and then stops", "someone walks ahead, stops and stands still",
                               "a person takes a few steps and comes to a halt"), "easy", 8.0, _walk(1.1, 4.5, 1.2)),
    _Recipe("run_forward", ("a person runs forward", "someone jogs quickly straight ahead",
                            "a person starts running and then slows to a stop"), "hard", 7.0, _run),
    _Recipe("side_step_left", ("a person side steps to the left", "someone steps sideways to their left",
                               "a person moves to the left with side steps"), "easy", 7.0, _side_step),
    _Recipe("shuffle_left_then_right", (
        "a person shuffles from right to left, then shuffles back to the right",
        "someone shuffles to the left and then back to the right",
        "a person side steps left and then returns to the right"), "easy", 8.0, _shuffle),
    _Recipe("turn_left", ("a person turns to the left", "someone turns ninety degrees to their left in place",
                          "a person rotates left on the spot"), "easy", 5.0, _turn(0.5 * np.pi, 3.4)),
    _Recipe("turn_around", ("a person turns around", "someone turns around in place to face the other way",
                            "a person spins around to look behind"), "easy", 6.0, _turn(np.pi, 4.4)),
    _Recipe("walk_turn_left", ("a person walks forward and turns left", "someone walks and curves to the left",
                               "a person walks ahead and makes a left turn"), "easy", 8.0, _walk_turn),
    _Recipe("step_in_place", ("a person steps in place", "someone marches on the spot",
                              "a person lifts their feet alternately without moving"), "easy", 6.0, _step_in_place),
    _Recipe("wave_right_hand", ("a person waves with the right hand", "someone raises their right hand and waves",
                                "a person waves hello with the right hand"), "easy", 6.2, _wave((1,))),
    _Recipe("wave_both_hands", ("a person waves both hands", "someone waves with both hands above the head",
                                "a person raises both hands and waves them"), "easy", 6.2, _wave((0, 1))),
    _Recipe("raise_right_arm", ("a person raises the right arm", "someone lifts their right arm up over the head",
                                "a person puts the right hand up and lowers it"), "easy", 5.6, _raise((1,))),
    _Recipe("raise_both_arms", ("a person raises both arms", "someone lifts both arms above the head",
                                "a person puts both hands up in the air"), "easy", 5.6, _raise((0, 1))),
    _Recipe("clap", ("a person claps hands", "someone claps their hands in front of the chest",
                     "a person applauds"), "easy", 6.2, _CLAP),
    _Recipe("squat", ("a person squats down and stands up", "someone does two squats",
                      "a person bends the knees to squat and rises again"), "easy", 7.2, _squat),
    _Recipe("bow", ("a person bows", "someone bends forward at the waist in a bow",
                    "a person takes a bow and stands back up"), "easy", 5.0, _bow),
    _Recipe("kick_right", ("a person kicks with the right foot", "someone does a front kick with the right leg",
                           "a person kicks forward with the right leg"), "hard", 5.0, _kick),
    _Recipe("jump_in_place", ("a person jumps in place", "someone jumps up and down twice",
                              "a person hops on the spot with both feet"), "hard", 6.0, _jump),
)

_MIRRORS: tuple[tuple[str, str, tuple[str, ...]], ...] = (
    ("side_step_right", "side_step_left", ("a person side steps to the right", "someone steps sideways to their right",
                                           "a person moves to the right with side steps")),
    ("shuffle_right_then_left", "shuffle_left_then_right", (
        "a person shuffles from left to right, then shuffles back to the left",
        "someone shuffles to the right and then back to the left",
        "a person side steps right and then returns to the left")),
    ("turn_right", "turn_left", ("a person turns to the right", "someone turns ninety degrees to their right in place",
                                 "a person rotates right on the spot")),
    ("walk_turn_right", "walk_turn_left", ("a person walks forward and turns right",
                                           "someone walks and curves to the right",
                                           "a person walks ahead and makes a right turn")),
    ("wave_left_hand", "wave_right_hand", ("a person waves with the left hand", "someone raises their left hand and waves",
                                           "a person waves hello with the left hand")),
    ("raise_left_arm", "raise_right_arm", ("a person raises the left arm", "someone lifts their left arm up over the head",
                                           "a person puts the left hand up and lowers it")),
    ("kick_left", "kick_right", ("a person kicks with the left foot", "someone does a front kick with the left leg",
                                 "a person kicks forward with the left leg")),
)


def builtin_motion_names() -> list[str]:
    """Names of the built-in motions, in library order."""
    return [r.name for r in _RECIPES] + [m[0] for m in _MIRRORS]


def builtin_mirror_pairs() -> list[tuple[str, str]]:
    """(motion, the motion it is the exact mirror image of)."""
    return [(m[0], m[1]) for m in _MIRRORS]


def _render(recipe: _Recipe, fps: float) -> np.ndarray:
    """Joint positions (T, 22, 3) of a recipe sampled at ``fps``."""
    t_fine = np.linspace(0.0, recipe.duration_s, int(round(recipe.duration_s * FINE_RATE_HZ)) + 1)
    b, holds = recipe.build(t_fine)
    flights = flight_intervals(holds)

    def settle(body: BodyInputs, z_nom: np.ndarray) -> None:
        nominal = np.c_[body.pelvis_pos_w[:, :2], z_nom]
        hips = hip_positions(nominal, pelvis_rotations(body.pelvis_ypr))
        body.pelvis_pos_w[:, 2] = pelvis_height(body.t_s, z_nom, hips, z_nom, body.ankle_pos_w, flights)

    balance_pelvis(b, holds, settle)
    n = int(np.floor(recipe.duration_s * fps + 1e-9)) + 1
    return assemble_joints(b.resample(np.arange(n) / fps))


def builtin_motions(fps: float = 50.0) -> list[HumanMotion]:
    """The built-in captioned motion library (deterministic), sampled at ``fps`` frames per second."""
    if not np.isfinite(fps) or not 5.0 <= fps <= 1000.0:
        raise LwbcError(f"builtin motions: fps must be between 5 and 1000, got {fps}")
    source = {"loader": "builtin", "generator_version": GENERATOR_VERSION, "fps": float(fps)}
    by_name, out = {}, []
    for r in _RECIPES:
        by_name[r.name] = joints = _render(r, fps)
        out.append(HumanMotion(r.name, joints, float(fps), r.captions, r.difficulty,
                               {**source, "recipe": r.name, "mirror_of": None}))
    difficulty = {r.name: r.difficulty for r in _RECIPES}
    for name, base, captions in _MIRRORS:
        out.append(HumanMotion(name, mirror_human_joints(by_name[base]), float(fps), captions,
                               difficulty[base], {**source, "recipe": base, "mirror_of": base}))
    return out
