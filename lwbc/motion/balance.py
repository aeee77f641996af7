"""Balance for the built-in library: a centre-of-mass plan that keeps the ZMP over the feet.

The zero-moment point (ZMP) reference follows the footstep plan (:func:`zmp_reference`): along
the stance foot in single support, from one foot to the next in double support, under the
middle of both feet when standing, undefined in flight. The horizontal pelvis trajectory is
then solved so the body's ZMP follows it (:func:`balance_pelvis`).

The solver is Kajita's preview control of the cart-table (linear inverted pendulum) model,
solved offline: preview control minimises sum Q (p_k - p*_k)^2 + R jerk_k^2 with the future
reference known over a finite window; here the whole plan is known in advance, so the same cost
is minimised over the whole clip at once, as one sparse least-squares problem
(:func:`plan_com`). Two things the recursive controller cannot do come for free: the clip
starts and ends at rest exactly (boundary conditions rather than a controller's transient), and
the pendulum frequency may vary in time, omega^2 = (g + z'')/z from the planned height, which
covers the pelvis bob of walking, the stance phases of running and jumping, and flight (no ZMP,
no horizontal force: the centre of mass moves ballistically).

The cart-table model treats the body as one point mass; the real body swings heavy legs and
arms. :func:`body_zmp` computes the multi-body ZMP of point masses placed like the G1's links
(masses from the G1's parameter table) and the plan is solved again against the reference minus
that model error (Kajita's second preview stage), a few times, until the two agree.
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.linalg import solveh_banded

from lwbc.motion.procedural import FOOT_CENTRE_X_M, GRAVITY_MPS2, heading_axes
from lwbc.motion.skeleton import JOINT_INDEX

PLAN_RATE_HZ = 100.0
"""Rate of the centre-of-mass plan (interpolated with a cubic spline onto the motion's grid)."""
ZMP_FOOT_X_M = (FOOT_CENTRE_X_M - 0.05, FOOT_CENTRE_X_M + 0.05)
"""ZMP path along a stance foot (heel-to-toe, from the ankle, foot frame) in single support."""
SHIFT_S = 0.5
"""Longest weight shift between the middle of the feet and one foot in a long double support."""

# Link masses (kg) of the G1 lumped per skeleton segment, and where along the segment their centre
# of mass sits (measured on the model at its home pose); arm points follow the G1's arm lengths.
_PELVIS_KG, _TORSO_KG = 3.813, 8.118
_THIGH_KG, _SHIN_KG, _FOOT_KG = 4.572, 1.932, 0.682
_UPPER_ARM_KG, _FOREARM_KG = 2.095, 1.424
_UPPER_ARM_RATIO, _FOREARM_RATIO = 0.913, 1.36
"""G1 upper arm / forearm length over the skeleton's, after retargeting's root scaling."""


def point_masses(joints_w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(T, M, 3) positions and (M,) masses of the G1-like point-mass model of a skeleton motion."""
    def at(a: str, b: str, u: float) -> np.ndarray:
        return joints_w[:, JOINT_INDEX[a]] + u * (joints_w[:, JOINT_INDEX[b]] - joints_w[:, JOINT_INDEX[a]])

    pts, kg = [joints_w[:, JOINT_INDEX["pelvis"]], at("spine3", "neck", 0.31)], [_PELVIS_KG, _TORSO_KG]
    for s in ("left", "right"):
        pts += [at(f"{s}_hip", f"{s}_knee", 0.41), at(f"{s}_knee", f"{s}_ankle", 0.40),
                at(f"{s}_ankle", f"{s}_foot", 0.2)]
        kg += [_THIGH_KG, _SHIN_KG, _FOOT_KG]
        shoulder, elbow, wrist = (joints_w[:, JOINT_INDEX[f"{s}_{n}"]] for n in ("shoulder", "elbow", "wrist"))
        elbow_r = shoulder + _UPPER_ARM_RATIO * (elbow - shoulder)
        pts += [shoulder + 0.44 * (elbow_r - shoulder), elbow_r + 0.5 * _FOREARM_RATIO * (wrist - elbow)]
        kg += [_UPPER_ARM_KG, _FOREARM_KG]
    return np.stack(pts, axis=1), np.array(kg)


def body_zmp(joints_w: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Multi-body ZMP (T, 2), centre of mass (T, 3) and its vertical acceleration (T,) of the
    point-mass model: z_mp = sum m (x (z'' + g) - z x'') / sum m (z'' + g)."""
    pos, kg = point_masses(joints_w)
    acc = np.gradient(np.gradient(pos, dt_s, axis=0), dt_s, axis=0)
    load = kg * (acc[..., 2] + GRAVITY_MPS2)
    num = np.einsum("tm,tmk->tk", load, pos[..., :2]) - np.einsum("m,tm,tmk->tk", kg, pos[..., 2], acc[..., :2])
    den = load.sum(axis=1)
    zmp = num / np.where(np.abs(den) > 1e-9, den, 1e-9)[:, None]
    com = np.einsum("m,tmk->tk", kg, pos) / kg.sum()
    return zmp, com, np.einsum("m,tm->t", kg, acc[..., 2]) / kg.sum()


def _foot_point(hold, x_f: np.ndarray) -> np.ndarray:
    fwd, _ = heading_axes(np.array(hold.yaw))
    return hold.xy_w + np.asarray(x_f)[..., None] * fwd


def zmp_reference(t_s: np.ndarray, holds: list, shift_s: float = SHIFT_S) -> tuple[np.ndarray, np.ndarray]:
    """ZMP reference (T, 2) and flight mask (T,) of a footstep plan (per side, its footholds).

    Single support: along the stance foot, ``ZMP_FOOT_X_M``. Double support: from where the last
    single support ended to where the next begins (a smooth cubic blend); longer than two
    shifts, it rests in the middle of the feet in between. Flight: NaN.
    """
    num = t_s.shape[0]
    which = np.full((num, 2), -1)
    for side, plan in enumerate(holds):
        for i, h in enumerate(plan):
            which[(t_s >= h.t_land) & (t_s <= h.t_lift), side] = i
    state = (which >= 0).astype(int) @ np.array([1, 2])
    ref = np.full((num, 2), np.nan)
    edges = np.flatnonzero(np.diff(state)) + 1
    runs = list(zip(np.r_[0, edges], np.r_[edges, num]))
    x0, x1 = ZMP_FOOT_X_M

    def single(a: int, b: int) -> tuple[np.ndarray, np.ndarray]:
        side = 0 if state[a] == 1 else 1
        h = holds[side][which[a, side]]
        u = (t_s[a:b] - t_s[a]) / max(t_s[b - 1] - t_s[a], 1e-9)
        return _foot_point(h, x0 + (x1 - x0) * u), h

    for k, (a, b) in enumerate(runs):
        if state[a] in (1, 2):
            ref[a:b] = single(a, b)[0]
        elif state[a] == 3:
            mid = np.mean([_foot_point(holds[s][which[a, s]], 0.5 * (x0 + x1)) for s in (0, 1)], axis=0)
            prev = single(*runs[k - 1])[0][-1] if k > 0 and state[runs[k - 1][0]] in (1, 2) else None
            nxt = single(*runs[k + 1])[0][0] if k + 1 < len(runs) and state[runs[k + 1][0]] in (1, 2) else None
            ref[a:b] = _double_support(t_s[a:b], prev, nxt, mid, shift_s)
    return ref, state == 0


def _double_support(t: np.ndarray, prev: np.ndarray | None, nxt: np.ndarray | None, mid: np.ndarray,
                    shift_s: float) -> np.ndarray:
    def blend(u: np.ndarray, p: np.ndarray, q: np.ndarray) -> np.ndarray:
        u = np.clip(u, 0.0, 1.0)[:, None]
        return p + (3 * u**2 - 2 * u**3) * (q - p)

    span = t[-1] - t[0] if t.size > 1 else 0.0
    if prev is not None and nxt is not None and span <= 2 * shift_s:
        return blend((t - t[0]) / max(span, 1e-9), prev, nxt)
    out = np.tile(mid, (t.size, 1))
    if prev is not None:
        m = t <= t[0] + shift_s
        out[m] = blend((t[m] - t[0]) / shift_s, prev, mid)
    if nxt is not None:
        m = t >= t[-1] - shift_s
        out[m] = blend((t[m] - t[-1] + shift_s) / shift_s, mid, nxt)
    return out


def _accumulate(ab: np.ndarray, atb: np.ndarray, start: np.ndarray, coef: np.ndarray, rhs: np.ndarray) -> None:
    """Add rows (each ``coef`` (R, w) on unknowns start..start+w-1, right-hand side ``rhs``
    (R, 2)) to the banded normal equations: ``ab`` lower band of A^T A, ``atb`` = A^T b."""
    width = coef.shape[1]
    for a in range(width):
        np.add.at(atb, start + a, coef[:, a:a + 1] * rhs)
        for c in range(a, width):
            np.add.at(ab[c - a], start + a, coef[:, a] * coef[:, c])


def plan_com(dt_s: float, zmp_ref: np.ndarray, omega2: np.ndarray, flight: np.ndarray,
             ends: tuple[np.ndarray, np.ndarray] | None = None,
             q: float = 1.0, r: float = 1e-11, w_flight: float = 1e-2) -> np.ndarray:
    """Horizontal centre of mass (T, 2) whose cart-table ZMP x - x''/omega^2 follows ``zmp_ref``.

    Minimises sum q (x_k - x''_k / omega_k^2 - p_k)^2 over supported frames + r sum jerk^2
    + w_flight sum x''^2 over flight frames, with the first and last three samples held at
    ``ends`` (default: the reference's first and last values; the clip starts and ends at rest).
    Finite differences at ``dt_s``; the normal equations are banded (half-bandwidth 3) and one
    banded Cholesky solves both axes.
    """
    num = zmp_ref.shape[0]
    k = np.arange(1, num - 1)
    supported = ~flight[k] & np.isfinite(zmp_ref[k]).all(axis=1)
    p = np.nan_to_num(zmp_ref)
    ab, atb = np.zeros((4, num)), np.zeros((num, 2))
    c = np.where(supported, 1.0 / np.maximum(omega2[k], 1.0), 0.0) / dt_s**2
    w = np.sqrt(q) * supported
    _accumulate(ab, atb, k - 1, w[:, None] * np.stack([-c, 1.0 + 2.0 * c, -c], 1), w[:, None] * p[k])
    wf = np.sqrt(w_flight) * flight[k] / dt_s**2
    _accumulate(ab, atb, k - 1, wf[:, None] * np.array([1.0, -2.0, 1.0]), np.zeros((k.size, 2)))
    jerk = np.sqrt(r) / dt_s**3 * np.array([-1.0, 3.0, -3.0, 1.0])
    _accumulate(ab, atb, np.arange(num - 3), np.tile(jerk, (num - 3, 1)), np.zeros((num - 3, 2)))
    first, last = p[np.flatnonzero(np.isfinite(zmp_ref).all(1))[[0, -1]]] if ends is None else ends
    held = np.r_[0, 1, 2, num - 3, num - 2, num - 1]
    _accumulate(ab, atb, held, np.full((6, 1), 1e3), 1e3 * np.array([first] * 3 + [last] * 3))
    return solveh_banded(ab, atb, lower=True)


def _to_fine(t_c: np.ndarray, x: np.ndarray, t_s: np.ndarray) -> np.ndarray:
    """The plan (at ``t_c``) on the motion's grid ``t_s`` (a C2 cubic spline)."""
    return CubicSpline(t_c, x, axis=0)(np.clip(t_s, t_c[0], t_c[-1]))


def balance_pelvis(b, holds: list, settle, iterations: int = 3, tol_m: float = 5e-4) -> dict:
    """Replace the body's horizontal pelvis trajectory by one whose multi-body ZMP follows the
    plan's reference (at most ``iterations`` model corrections; fewer once a correction moves the
    pelvis by less than ``tol_m``, or the model's ZMP is within ``tol_m`` of the reference).
    ``settle(body, z_nominal)`` sets a body's pelvis height from its nominal height for its
    current horizontal path (reach limits, flight arcs). The corrections run on a copy of the
    body at ``PLAN_RATE_HZ``; the body is settled before them, once between them and after them.
    Returns diagnostics."""
    from lwbc.motion.procedural import assemble_joints, move_pelvis

    dt = 1.0 / PLAN_RATE_HZ
    t_c = np.minimum(np.arange(b.t_s[0], b.t_s[-1] + 1e-9, dt), b.t_s[-1])
    ref, flight = zmp_reference(t_c, holds)
    ok = ~flight & np.isfinite(ref).all(axis=1)
    z_fine = b.pelvis_pos_w[:, 2].copy()
    err, done, joints, moved_from = np.inf, 0, None, None
    for done in range(iterations + 1):
        if done == 0:
            # the height depends on the horizontal path only through the legs' reach: it is
            # settled on the fine grid (where the flight arcs are exact) before, once between and
            # after the corrections
            settle(b, z_fine)
            coarse = b.resample(t_c)
        elif done == 2:
            b.pelvis_pos_w[:, :2] = _to_fine(t_c, coarse.pelvis_pos_w[:, :2], b.t_s)
            settle(b, z_fine)
            coarse.pelvis_pos_w[:, 2] = np.interp(t_c, b.t_s, b.pelvis_pos_w[:, 2])
        # only the pelvis moves between evaluations: the upper body follows it, the legs are re-solved
        joints = assemble_joints(coarse) if joints is None else move_pelvis(joints, coarse, moved_from)
        moved_from = coarse.pelvis_pos_w.copy()
        zmp, com, com_acc_z = body_zmp(joints, dt)
        err = float(np.abs(zmp - ref)[ok].max()) if ok.any() else 0.0
        if done == iterations or err < tol_m:
            break
        omega2 = (GRAVITY_MPS2 + com_acc_z) / com[:, 2]
        x = coarse.pelvis_pos_w[:, :2]
        acc = np.gradient(np.gradient(x, dt, axis=0), dt, axis=0)
        model_err = zmp - (x - acc / np.maximum(omega2, 1.0)[:, None])
        # at rest the centre of mass is over the reference: the pelvis sits off it by the static offset
        offset = com[:, :2] - x
        ends = (ref[0] - offset[0], ref[-1] - offset[-1])
        x_new = plan_com(dt, ref - model_err, omega2, flight, ends)
        change = float(np.abs(x_new - x).max())
        coarse.pelvis_pos_w[:, :2] = x_new
        if change < tol_m:
            break
    b.pelvis_pos_w[:, :2] = _to_fine(t_c, coarse.pelvis_pos_w[:, :2], b.t_s)
    settle(b, z_fine)
    return {"max_zmp_err_m": err, "iterations": done}


__all__ = ["balance_pelvis", "body_zmp", "plan_com", "point_masses", "zmp_reference"]
