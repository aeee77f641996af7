"""Gait planning for the built-in motion library: footsteps, foot trajectories, pelvis height.

A gait (:class:`GaitCfg`) gives step timing and foot shape as tables over body speed. Footholds
are planned along a horizontal body path so the pelvis passes over each stance foot; the feet
then follow swing arcs between footholds and roll heel-to-toe on the ground, so stance feet never
slide. The pelvis height keeps both legs within reach and makes flight phases ballistic.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lwbc.errors import LwbcError
from lwbc.motion.procedural import (
    ANKLE_HEIGHT_M, FOOT_CENTRE_X_M, GRAVITY_MPS2, HEEL_SOLE_F, LEG_REACH_M, SIDES, STANCE_HALF_WIDTH_M, TOE_SOLE_F,
    heading_axes, mat_vec, plateau_step, quintic_hermite, rot_zy, smootherstep,
)


WALK_HALF_WIDTH_M = STANCE_HALF_WIDTH_M
"""Lateral ankle offset from the path when walking or stepping (the standing stance's)."""


@dataclass(frozen=True)
class GaitCfg:
    """Step timing and foot shape of a gait; each table is interpolated over body speed (m/s)."""

    speeds_m_per_s: tuple[float, ...]
    """Body speeds at which the tables are given, increasing."""
    period_s: tuple[float, ...]
    """Time between consecutive lift-offs (one step)."""
    swing_s: tuple[float, ...]
    """Time a foot is in the air per step; longer than ``period_s`` gives flight phases."""
    swing_height_m: tuple[float, ...]
    """Extra ankle lift at mid-swing."""
    half_width_m: tuple[float, ...]
    """Lateral ankle offset from the body path."""
    push_pitch_per_m: float = 0.0
    """Push-off heel lift (rad) per metre of forward foot travel in the coming swing (0: the
    G1's flat-footed gait, whose support polygon is the whole sole throughout a stance)."""
    max_push_pitch: float = 0.9
    """Largest push-off pitch (rad)."""
    land_pitch_per_m: float = 0.0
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
    swing_settle: float = 0.06
    """Fraction of the swing at its end in which the foot only sets down (no horizontal motion)."""
    swing_ramp: float = 0.25
    swing_turn_delay: float = 0.15
    """Fraction of the swing at each end in which the foot keeps its yaw and pitch."""
    swing_clearance_m: float = 0.006
    """Height the foot rises (and falls) within ``swing_clear_frac`` of the swing at each end,
    on top of the swing's arc: the sole clears the floor at once."""
    swing_clear_frac: float = 0.15
    """Fraction of the swing spent speeding the foot up (and as much slowing it down): the foot
    cruises in between, so its peak speed, and the leg's joint speeds, are 1 / (1 - ramp) times
    the average rather than 1.875 times (a quintic)."""
    """Fraction of the swing at its start in which the foot only rises."""
    over_foot_frac: float = 0.4
    """Point of a stance (fraction from touch-down) at which the pelvis passes over the foot."""

    def __post_init__(self) -> None:
        n = len(self.speeds_m_per_s)
        for name in ("period_s", "swing_s", "swing_height_m", "half_width_m"):
            if len(getattr(self, name)) != n:
                raise LwbcError(f"GaitCfg.{name} needs {n} values (one per speed), got {len(getattr(self, name))}")
        if n == 0 or np.any(np.diff(self.speeds_m_per_s) <= 0):
            raise LwbcError(f"GaitCfg.speeds_m_per_s must be non-empty and increasing, got {self.speeds_m_per_s}")
        if np.any(2 * np.asarray(self.period_s) <= np.asarray(self.swing_s)) or min(self.swing_s) <= 0:
            raise LwbcError("GaitCfg: each swing must be positive and shorter than two step periods")
        if not 0.0 <= self.swing_delay < 0.5 or not 0.0 < self.land_roll_frac + self.push_roll_frac <= 1.0:
            raise LwbcError("GaitCfg: swing_delay must be in [0, 0.5) and the two roll fractions sum to at most 1")

    def at(self, table: str, speed_m_per_s: float) -> float:
        """Value of a speed table (``period_s``, ``swing_s``, ...) at a body speed."""
        return float(np.interp(speed_m_per_s, self.speeds_m_per_s, getattr(self, table)))


def make_gait_cfg(period_s: float, swing_s: float, swing_height_m: float,
                  half_width_m: float = STANCE_HALF_WIDTH_M, **overrides: float) -> GaitCfg:
    """A gait with the same timing at every speed (stepping, side steps, turns)."""
    return GaitCfg((0.0,), (period_s,), (swing_s,), (swing_height_m,), (half_width_m,), **overrides)


def make_walk_gait_cfg() -> GaitCfg:
    """Walking for the G1: flat-footed (the whole sole is the support polygon throughout a stance),
    cadence rising from 120 to 176 steps/min between 0.6 and 1.5 m/s: short steps keep the flat
    stance foot within the ankle's range and the joints under 8 rad/s."""
    w = WALK_HALF_WIDTH_M
    return GaitCfg((0.0, 0.6, 1.1, 1.5), (0.5, 0.5, 0.42, 0.34), (0.38, 0.38, 0.34, 0.29),
                   (0.05, 0.05, 0.045, 0.03), (w, w, w, w), swing_delay=0.03, swing_settle=0.03)


def make_run_gait_cfg() -> GaitCfg:
    """Running for the G1: a quick, low jog, 180 steps/min at 2.1 m/s (skeleton units) with
    0.22 s stance and 0.06 s flight; walk-like from rest. Short, flat strides keep the joints
    under 8 rad/s."""
    w = WALK_HALF_WIDTH_M
    return GaitCfg((0.0, 1.0, 1.6, 2.1), (0.44, 0.40, 0.36, 0.34), (0.34, 0.38, 0.44, 0.46),
                   (0.05, 0.05, 0.05, 0.05), (w, w, 0.115, 0.11), swing_delay=0.02, swing_settle=0.02,
                   swing_clearance_m=0.015, swing_clear_frac=0.15)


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
    fwd, left = heading_axes(np.array(yaw))
    return [[Foothold(np.asarray(xy_w) - FOOT_CENTRE_X_M * fwd + s * half_width_m * left, yaw)] for s in SIDES]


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
            fwd, left = heading_axes(np.array(yaw))
            target = xy - FOOT_CENTRE_X_M * fwd + SIDES[side] * half * left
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
    return flat + mat_vec(rot_zy(yaw, np.zeros_like(pitch)), pivot) - mat_vec(rot_zy(yaw, pitch), pivot)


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
            s = plateau_step((u - a) / (1.0 - a - gait.swing_settle), gait.swing_ramp)[:, None]
            a0 = _rolled_ankle(h, np.array([h.pitch_off]))[0]
            a1 = _rolled_ankle(nxt, np.array([nxt.pitch_land]))[0]
            ankle[m, side, :2] = a0[:2] + s * (a1[:2] - a0[:2]) + np.sin(np.pi * s) * _swing_bulge(
                a0[:2], a1[:2], holds[1 - side], 0.5 * (h.t_lift + nxt.t_land))
            # a quick, small clearance lift at both ends, so the sole leaves (and meets) the floor at
            # once rather than skimming it while the foot already travels
            f = gait.swing_clear_frac
            clear = gait.swing_clearance_m * smootherstep(u / f) * smootherstep((1.0 - u) / f)
            ankle[m, side, 2] = (a0[2] + smootherstep(u) * (a1[2] - a0[2]) + clear
                                 + nxt.swing_height_m * np.sin(np.pi * u) ** 2)
            # the foot turns in the middle of the swing only, clear of the floor: turning a foot whose
            # toe or heel is still down would drag it along the floor
            r = gait.swing_turn_delay
            turn = smootherstep((u - r) / (1.0 - 2.0 * r))
            yaw[m, side] = h.yaw + turn * (nxt.yaw - h.yaw)
            pitch[m, side] = h.pitch_off + turn * (nxt.pitch_land - h.pitch_off)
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


def pelvis_height(t_s: np.ndarray, z_nom: np.ndarray, hips_w: np.ndarray, pelvis_z_ref: np.ndarray,
                  ankle_w: np.ndarray, flights: list[tuple[float, float]],
                  sigma_s: float = 0.03, blend_s: float = 0.12) -> np.ndarray:
    """Pelvis height: the nominal height lowered smoothly where a leg would over-reach, with
    ballistic arcs in flight phases joined to the supported parts with continuous velocity and
    acceleration (the body leaves and meets the ground at -g, as it does when the feet stop or
    start pushing; a jump in acceleration would ask the floor to pull).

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
    az = np.gradient(vz, dt)
    z_out = z.copy()
    g = GRAVITY_MPS2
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
        def gap(t_e: float, z_e: float, v_e: float) -> tuple[float, float, float]:
            return (z_e - np.interp(t_e, t_s, z), v_e - np.interp(t_e, t_s, vz), -g - np.interp(t_e, t_s, az))

        if np.isfinite(t_a) and np.isfinite(t_b) and t_b - t_a <= 2 * blend_s:
            m = (t_s > t_a) & (t_s < t_b)
            z_out[m] = z[m] + quintic_hermite(t_s[m], t_a, t_b, gap(t_a, za, va), gap(t_b, zb, vb))
            continue
        if np.isfinite(t_a):
            m = (t_s > t_a) & (t_s < t_a + blend_s)
            z_out[m] = z[m] + quintic_hermite(t_s[m], t_a, t_a + blend_s, gap(t_a, za, va), (0.0, 0.0, 0.0))
        if np.isfinite(t_b):
            m = (t_s > t_b - blend_s) & (t_s < t_b)
            z_out[m] = z[m] + quintic_hermite(t_s[m], t_b - blend_s, t_b, (0.0, 0.0, 0.0), gap(t_b, zb, vb))
    return z_out
