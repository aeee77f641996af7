"""Locomotion recipes of the built-in motion library (:mod:`lwbc.motion.builtin`): walking,
running, side steps, turns and stepping in place.

Each recipe is a body velocity and heading profile (:class:`~lwbc.motion.gait.Path`) and a gait
(:class:`~lwbc.motion.gait.GaitCfg`); one shared body model turns them into a footstep plan,
pelvis sway and rotation, torso lean and arm swing. The speeds ramp up from and back down to a
standstill inside the clip, so every motion starts and ends standing.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import gaussian_filter1d

from lwbc.motion.builtin_kit import REST_HAND, Build, Holds, set_feet, standing_body
from lwbc.motion.gait import (
    WALK_HALF_WIDTH_M, GaitCfg, Path, contact_loads, make_gait_cfg, make_path, make_run_gait_cfg, make_walk_gait_cfg,
    plan_footholds,
)
from lwbc.motion.procedural import SIDES, STAND_PELVIS_Z_M, BodyInputs, heading_axes, smootherstep, window


def _locomotion(t: np.ndarray, path: Path, gait: GaitCfg,
                segments: list[tuple[int, float, float]]) -> tuple[BodyInputs, Holds]:
    """Walking/running body: footstep plan, pelvis sway and rotation, torso lean, arm swing."""
    b, _ = standing_body(t)
    holds = plan_footholds(path, gait, segments)
    set_feet(b, holds, gait)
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


def walk(speed_m_per_s: float, t_off: float, ramp_s: float) -> Build:
    """Walking straight ahead (backwards for a negative speed) from 0.8 s until ``t_off``."""
    def build(t: np.ndarray) -> tuple[BodyInputs, Holds]:
        path = _path(t, v_fwd=speed_m_per_s * window(t, 0.8, t_off, ramp_s))
        return _locomotion(t, path, make_walk_gait_cfg(), [(1, 0.8, t_off)])
    return build


def run_forward(t: np.ndarray) -> tuple[BodyInputs, Holds]:
    """Running straight ahead at 1.75 m/s, starting and stopping within the clip."""
    path = _path(t, v_fwd=1.75 * window(t, 0.8, 6.0, 1.6))
    return _locomotion(t, path, make_run_gait_cfg(), [(1, 0.8, 6.0)])


def side_step(t: np.ndarray) -> tuple[BodyInputs, Holds]:
    """Side steps to the left."""
    path = _path(t, v_lat=0.33 * window(t, 0.8, 5.8, 0.8))
    return _locomotion(t, path, make_gait_cfg(0.45, 0.30, 0.05, WALK_HALF_WIDTH_M), [(0, 0.8, 5.8)])


def shuffle(t: np.ndarray) -> tuple[BodyInputs, Holds]:
    """Side steps to the left, then back to the right."""
    v = 0.35 * (window(t, 0.6, 3.2, 0.6) - window(t, 4.0, 6.6, 0.6))
    gait = make_gait_cfg(0.40, 0.26, 0.04, WALK_HALF_WIDTH_M)
    return _locomotion(t, _path(t, v_lat=v), gait, [(0, 0.6, 3.2), (1, 4.0, 6.6)])


def turn(angle_rad: float, t_end: float) -> Build:
    """Turning on the spot by ``angle_rad`` (positive: left), done by ``t_end``."""
    def build(t: np.ndarray) -> tuple[BodyInputs, Holds]:
        path = _path(t, yaw=angle_rad * smootherstep((t - 0.8) / (t_end - 0.8)))
        return _locomotion(t, path, make_gait_cfg(0.55, 0.40, 0.05, WALK_HALF_WIDTH_M), [(0, 0.8, t_end)])
    return build


def walk_turn(t: np.ndarray) -> tuple[BodyInputs, Holds]:
    """Walking forward while curving a quarter turn to the left."""
    path = _path(t, v_fwd=1.0 * window(t, 0.8, 6.2, 1.2), yaw=0.5 * np.pi * smootherstep((t - 2.0) / 3.4))
    return _locomotion(t, path, make_walk_gait_cfg(), [(1, 0.8, 6.2)])


def step_in_place(t: np.ndarray) -> tuple[BodyInputs, Holds]:
    """Marching on the spot."""
    return _locomotion(t, _path(t), make_gait_cfg(0.55, 0.38, 0.10, WALK_HALF_WIDTH_M), [(1, 0.8, 5.0)])
