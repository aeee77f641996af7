"""Balance for captured clips: a pelvis correction that keeps the robot's ZMP over its feet.

A retargeted human is not balanced as a G1: the robot's mass sits differently (heavy legs,
light arms, a locked waist) and its feet, scaled with its legs, stand relatively wider apart,
so the zero-moment point computed from the robot's own inverse dynamics (exactly as
:mod:`lwbc.motion.check` computes it) leaves the support polygon for much of a step: in a walk
the centre of mass does not sway far enough over the stance foot. The footsteps and their timing
are the human's and stay as they are; what changes is the horizontal path of the upper body, in
the manner of :mod:`lwbc.motion.balance` (Kajita's preview control solved offline):

1. From the retargeted clip, the robot's ZMP, support polygon (sole points on the floor), flight
   frames and centre of mass, frame by frame (:meth:`~lwbc.motion.check.FeasibilityChecker.support`).
2. A desired ZMP: the measured one where it is inside the polygon by ``margin_m``, else the
   nearest point that is (:func:`desired_zmp`).
3. A horizontal correction d(t) of the upper body whose cart-table ZMP change d - d''/omega^2
   (omega^2 = (g + z_c'')/z_c from the robot's centre of mass) makes up the difference, with a
   jerk penalty, d'' kept small in flight (the body moves ballistically there) and d kept small
   where nothing is wrong (:func:`plan_correction`; one banded least-squares solve).
4. Pelvis, torso, elbow and hand targets move by d, the knees by half of it, the feet not at all,
   and the clip is solved again from the previous solution.

The cart-table model ignores how the legs and arms move with the correction; measuring the
robot's ZMP again and repeating (at most ``balance_iterations`` times) removes what it misses,
like the model-error stage of the built-in planner.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.linalg import solveh_banded
from scipy.spatial import ConvexHull, QhullError

from lwbc.motion.balance import _accumulate
from lwbc.motion.procedural import GRAVITY_MPS2
from lwbc.motion.scaling import POS_TARGETS, RetargetTargets

SHIFTED_TARGETS: dict[str, float] = {
    "pelvis": 1.0, "torso": 1.0, "left_elbow": 1.0, "right_elbow": 1.0, "left_hand": 1.0, "right_hand": 1.0,
    "left_knee": 0.5, "right_knee": 0.5,
}
"""How much of the correction each position target takes (the feet keep the human's footsteps)."""


def _nearest_on_segment(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    u = np.clip(np.dot(p - a, ab) / max(float(np.dot(ab, ab)), 1e-18), 0.0, 1.0)
    return a + u * ab


def nearest_inside(points_xy: np.ndarray, p: np.ndarray, margin_m: float) -> np.ndarray:
    """The point nearest to ``p`` that lies at least ``margin_m`` inside the convex hull of
    ``points_xy`` (``p`` itself when it does); for a hull thinner than twice the margin, or
    collinear points, the nearest point of the hull's centre line or segment."""
    pts = np.asarray(points_xy, dtype=np.float64).reshape(-1, 2)
    if pts.shape[0] == 0:
        return p
    try:
        hull = ConvexHull(pts)
    except (QhullError, ValueError):
        d = pts[:, None] - pts[None]
        i, j = np.unravel_index(np.argmax(np.sum(d * d, -1)), (len(pts), len(pts)))
        return _nearest_on_segment(p, pts[i], pts[j])
    normals, offsets = hull.equations[:, :2], hull.equations[:, 2]  # n . x + c <= 0 inside
    shrunk = offsets + margin_m
    if np.all(normals @ p + shrunk <= 0.0):
        return p
    # The shrunk polygon is the intersection of the shifted half-planes: its vertices are the
    # pairwise intersections that satisfy every constraint; the nearest point lies on its boundary.
    verts = []
    n = len(shrunk)
    for i in range(n):
        for j in range(i + 1, n):
            a = np.array([normals[i], normals[j]])
            if abs(np.linalg.det(a)) < 1e-12:
                continue
            v = np.linalg.solve(a, -np.array([shrunk[i], shrunk[j]]))
            if np.all(normals @ v + shrunk <= 1e-9):
                verts.append(v)
    if len(verts) < 3:
        centre = pts[hull.vertices].mean(axis=0)
        return centre if not verts else np.mean(verts, axis=0)
    verts = np.array(verts)
    order = np.argsort(np.arctan2(*(verts - verts.mean(axis=0)).T[::-1]))
    verts = verts[order]
    cands = [_nearest_on_segment(p, verts[k], verts[(k + 1) % len(verts)]) for k in range(len(verts))]
    return min(cands, key=lambda c: float(np.sum((c - p) ** 2)))


def desired_zmp(support: dict, margin_m: float) -> np.ndarray:
    """(T, 2) ZMP wanted in each supported frame (NaN in flight): the measured ZMP moved at least
    ``margin_m`` inside the support polygon."""
    zmp, soles, touching, flight = support["zmp"], support["soles"], support["touching"], support["flight"]
    out = np.full(zmp.shape, np.nan)
    for t in np.nonzero(~flight)[0]:
        pts = soles[t][touching[t]][:, :2]
        p = zmp[t] if np.all(np.isfinite(zmp[t])) else pts.mean(axis=0)
        out[t] = nearest_inside(pts, p, margin_m)
    return out


def second_difference(x: np.ndarray, dt_s: float) -> np.ndarray:
    """x'' (T, ...) by central differences, the ends taking their neighbours' (as the feasibility
    check's finite differences do)."""
    acc = np.zeros_like(x)
    if x.shape[0] > 2:
        acc[1:-1] = (x[2:] - 2.0 * x[1:-1] + x[:-2]) / dt_s**2
        acc[0], acc[-1] = acc[1], acc[-2]
    return acc


def plan_correction(dt_s: float, err: np.ndarray, omega2: np.ndarray, flight: np.ndarray,
                    base: np.ndarray | None = None, r: float = 1e-9, w_flight: float = 1e-2,
                    w_still: float = 1e-3, still: np.ndarray | None = None) -> np.ndarray:
    """Horizontal correction d (T, 2) of a path ``base`` (T, 2; default zero) whose cart-table ZMP
    change d_k - d''_k / omega_k^2 follows ``err`` (T, 2) on supported frames, minimising also
    r sum jerk(base + d)^2, w_flight sum d''^2 over flight frames and w_still sum (d - still)^2
    (``still`` default zero: a correction nothing asks for stays zero). Second differences at the
    first and last frame are their neighbours' (as the feasibility check's are). One banded
    Cholesky solves both axes."""
    num = err.shape[0]
    ab, atb = np.zeros((4, num)), np.zeros((num, 2))
    rows = np.arange(num)
    centre = np.clip(rows, 1, num - 2)  # the frame whose second difference frame k uses
    supported = ~flight & np.isfinite(err).all(axis=1)
    c = np.where(supported, 1.0 / np.maximum(omega2, 1.0), 0.0) / dt_s**2
    # row k: d_k - c (d_{m-1} - 2 d_m + d_{m+1}), m = centre[k]; a window of 3 starting at m - 1
    # with d_k folded in (k lies inside it: its middle, or an end at the clip's ends)
    coef = np.stack([-c, 2.0 * c, -c], axis=1)
    coef[rows, rows - (centre - 1)] += 1.0
    w = supported.astype(np.float64)
    _accumulate(ab, atb, centre - 1, w[:, None] * coef, w[:, None] * np.nan_to_num(err))
    wf = np.sqrt(w_flight) * flight[centre] / dt_s**2
    _accumulate(ab, atb, centre - 1, wf[:, None] * np.array([1.0, -2.0, 1.0]), np.zeros((num, 2)))
    jerk = np.array([-1.0, 3.0, -3.0, 1.0])
    base_jerk = np.zeros((num - 3, 2)) if base is None else np.stack(
        [base[k:num - 3 + k] for k in range(4)], axis=-1) @ jerk
    scale = np.sqrt(r) / dt_s**3
    _accumulate(ab, atb, np.arange(num - 3), np.tile(scale * jerk, (num - 3, 1)), -scale * base_jerk)
    rest = np.zeros((num, 2)) if still is None else still
    _accumulate(ab, atb, rows, np.full((num, 1), np.sqrt(w_still)), np.sqrt(w_still) * rest)
    return solveh_banded(ab, atb, lower=True)


def plan_pelvis(dt_s: float, support: dict, base_xy: np.ndarray, path_xy: np.ndarray, omega2: np.ndarray,
                margin_m: float, rounds: int = 3, model_hz: float = 5.0, w_shift: float = 1e-3) -> np.ndarray:
    """A smooth horizontal pelvis path (T, 2) near ``path_xy`` whose ZMP lies ``margin_m`` inside
    support, given the clip measured with the pelvis at ``base_xy``.

    What the cart-table term does not explain of the measured ZMP (legs, arms, rotations) is the
    model error; it is low-passed at ``model_hz`` (a pelvis that jolts makes the legs jolt too,
    which a smooth pelvis removes, so those spikes are not to be chased) and assumed to stay as
    the pelvis moves. The ZMP the path would have is then pulled inside support and the path
    planned again, ``rounds`` times, each round's change weighted by ``w_shift`` (m^-2, against
    the ZMP's squared error)."""
    flight = support["flight"]
    zmp = support["zmp"]
    model = zmp - (base_xy - second_difference(base_xy, dt_s) / np.maximum(omega2, 1.0)[:, None])
    ok = np.isfinite(model).all(axis=1) & ~flight
    model = np.where(ok[:, None], model, np.nan)
    model = _lowpass_masked(model, ok, dt_s, model_hz)
    path = path_xy.copy()
    for _ in range(rounds):
        predicted = path - second_difference(path, dt_s) / np.maximum(omega2, 1.0)[:, None] + model
        wanted = desired_zmp({**support, "zmp": predicted}, margin_m)
        err = np.where(ok[:, None], wanted - predicted, np.nan)
        path = path + plan_correction(dt_s, err, omega2, flight, base=path, w_still=w_shift)
    return path


def _lowpass_masked(x: np.ndarray, ok: np.ndarray, dt_s: float, cutoff_hz: float) -> np.ndarray:
    """Zero-phase low-pass of (T, 2) values defined where ``ok`` (gaps interpolated, then left 0)."""
    from scipy.signal import butter, filtfilt

    if not ok.any():
        return np.zeros_like(x)
    idx = np.arange(x.shape[0])
    filled = np.stack([np.interp(idx, idx[ok], x[ok, k]) for k in range(x.shape[1])], axis=1)
    nyquist = 0.5 / dt_s
    if cutoff_hz < nyquist and x.shape[0] > 15:
        b, a = butter(2, cutoff_hz / nyquist)
        filled = filtfilt(b, a, filled, axis=0)
    return np.where(ok[:, None], filled, 0.0)


def shift_targets(targets: RetargetTargets, delta_xy: np.ndarray) -> RetargetTargets:
    """The targets with the upper body (and half the knees) moved horizontally by ``delta_xy`` (T, 2)."""
    pos = targets.pos_w.copy()
    for name, share in SHIFTED_TARGETS.items():
        pos[:, POS_TARGETS.index(name), :2] += share * delta_xy
    return dataclasses.replace(targets, pos_w=pos)


def _inside_share(support: dict) -> float:
    supported = support["margin_m"][~support["flight"]]
    return float(np.mean(supported > 0.0)) if supported.size else 1.0


def smooth_base(qpos: np.ndarray, dt_s: float, cutoff_hz: float) -> np.ndarray:
    """``qpos`` with the base position and orientation low-passed at ``cutoff_hz`` (zero phase;
    quaternion signs made continuous first, the result renormalised)."""
    from scipy.signal import butter, filtfilt

    out = qpos.copy()
    quat = qpos[:, 3:7].copy()
    flip = np.cumsum(np.r_[0, np.sum(quat[1:] * quat[:-1], axis=1) < 0]) % 2 == 1
    quat[flip] *= -1.0
    nyquist = 0.5 / dt_s
    if cutoff_hz < nyquist and qpos.shape[0] > 15:
        b, a = butter(2, cutoff_hz / nyquist)
        out[:, :3] = filtfilt(b, a, qpos[:, :3], axis=0)
        quat = filtfilt(b, a, quat, axis=0)
    out[:, 3:7] = quat / np.linalg.norm(quat, axis=1, keepdims=True)
    return out


def balance_capture(solver, targets: RetargetTargets, qpos: np.ndarray, iterations: int = 4,
                    margin_m: float = 0.015, goal_share: float = 0.99, base_hz: float = 4.0,
                    model_hz: float = 5.0, step: float = 1.0, w_shift: float = 1e-2) -> tuple[np.ndarray, RetargetTargets, dict]:
    """Re-plan a retargeted captured clip's horizontal pelvis path until its ZMP lies inside
    support in ``goal_share`` of the supported frames (or ``iterations`` plans were made); returns
    the best configurations found, their targets and diagnostics.

    The base is held on a smooth path and only the joints are solved: millimetres of a base that
    wanders at 50 Hz are metres per second squared, which the ZMP sees. The path's height and
    orientation are the solved base's low-passed at ``base_hz``; its horizontal part is planned."""
    from lwbc.motion.check import FeasibilityChecker

    checker = FeasibilityChecker(solver.cfg.num_dof)
    fps = solver.cfg.fps
    dt = 1.0 / fps
    pelvis = POS_TARGETS.index("pelvis")
    human_xy = targets.pos_w[:, pelvis, :2].copy()
    first = _inside_share(checker.support(qpos, fps))
    # a smooth base first: the clip as the rest of the stage sees it
    qpos, _ = solver.solve(targets, smooth_base(qpos, dt, base_hz), hold_base=True)
    base = qpos[:, :7].copy()
    sup = checker.support(qpos, fps)
    best_share = _inside_share(sup)
    best = (qpos, targets, np.zeros_like(human_xy))
    done, shares = 0, [first, best_share]
    for done in range(1, iterations + 1):
        if best_share >= goal_share:
            done -= 1
            break
        com = sup["com_w"]
        omega2 = (GRAVITY_MPS2 + second_difference(com[:, 2], dt)) / np.maximum(com[:, 2], 0.1)
        planned = plan_pelvis(dt, sup, qpos[:, :2], human_xy, omega2, margin_m, model_hz=model_hz, w_shift=w_shift)
        # a damped fixed-point step: the legs answer a moved pelvis, which moves the model error
        path = qpos[:, :2] + step * (planned - qpos[:, :2])
        shift = path - human_xy
        shifted = shift_targets(targets, shift)
        start = qpos.copy()
        start[:, :7] = base
        start[:, :2] = path
        qpos, _ = solver.solve(shifted, start, hold_base=True)
        sup = checker.support(qpos, fps)
        share = _inside_share(sup)
        shares.append(share)
        if share > best_share:
            best_share, best = share, (qpos, shifted, shift)
    qpos, shifted, shift = best
    return qpos, shifted, {"balance_iterations": done, "zmp_inside_share_unbalanced": first,
                           "zmp_inside_share_balanced": best_share,
                           "zmp_inside_share_per_iteration": shares,
                           "max_balance_shift_m": float(np.abs(shift).max())}
