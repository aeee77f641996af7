"""Feasibility of retargeted clips: could a G1 perform each one?

Per clip, on the G1 model of the library's DoF count:

- **ZMP against the support polygon.** The reference's qpos is finite-differenced into qvel and
  qacc (MuJoCo's tangent convention, :func:`lwbc.motion.lm.difference_qpos`) and
  ``mj_inverse`` (contacts and limits disabled) gives the generalised force the motion needs.
  Its floating-base rows are the external wrench the floor must supply: the force in the world
  frame and the torque about the pelvis origin in the pelvis frame. The zero-moment point is
  where that wrench has no horizontal moment on the floor (:func:`zmp_from_wrench`). The support
  polygon is the convex hull of the sole points (the ends of the foot capsules, at the bottom of
  their radius) lower than ``contact_tol_m``. A frame with no foot on the floor
  (:func:`feet_on_floor`), or one where the floor
  carries less than ``unloaded_share`` of the body weight (the instants of take-off and landing,
  when a foot is near the floor but the body falls freely: the ZMP of a vanishing force is
  undefined), is a flight frame and is left out of the ZMP share (its share is reported).
- **Joint speed** between consecutive frames, **joint limits** (violations, and the share of
  frames with some joint within ``near_limit_rad`` of a limit).
- **Planted feet**: a foot is planted where its lowest sole point is below ``planted_height_m``,
  its lowest material point moves slower than ``planted_vz_m_per_s`` vertically and
  ``planted_slide_m_per_s`` horizontally, for at least ``planted_min_s``. Float is that point's
  height above the floor, slide its horizontal speed.
- **Keypoint speed**, peak over the clip and over its first ``start_window_s``.

The verdict applies :class:`CheckCfg`'s thresholds. Clips whose name or caption names a kick or a
jump (:func:`is_agile`) may move their joints faster.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import mujoco
import numpy as np
from scipy.ndimage import binary_opening
from scipy.spatial import ConvexHull, QhullError

from lwbc.errors import LwbcError
from lwbc.motion.lm import difference_qpos
from lwbc.motion.library import MotionClip, MotionLibrary

AGILE_WORDS = ("kick", "kicks", "kicking", "jump", "jumps", "jumping", "hop", "hops", "hopping", "leap", "leaps")
"""Words in a clip's name (underscores read as spaces) or captions that mark it agile."""


@dataclass(frozen=True)
class CheckCfg:
    """Thresholds of the verdict and the detection tolerances."""

    min_zmp_inside_share: float = 0.95
    """Share of non-flight frames whose ZMP must lie inside the support polygon."""
    max_joint_speed_rad_per_s: float = 8.0
    """Peak joint speed allowed."""
    max_joint_speed_agile_rad_per_s: float = 12.0
    """Peak joint speed allowed for kicks and jumps (:func:`is_agile`)."""
    max_limit_violations: int = 0
    """Joint-frame values beyond a joint limit allowed."""
    max_float_mm: float = 3.0
    """Largest height of a planted foot's sole above the floor."""
    contact_tol_m: float = 0.01
    """A sole point lower than this belongs to the support polygon."""
    touch_tol_m: float = 0.004
    """A foot whose lowest sole point is lower than this is on the floor (else: flight) ..."""
    arrive_m_per_s: float = 0.1
    """... unless that point is still falling faster than this (a foot about to land carries no
    weight yet: the frame straddles the touchdown)."""
    unloaded_share: float = 0.25
    """A frame whose vertical floor force is below this share of the body weight is in flight."""
    near_limit_rad: float = 0.02
    """A joint this close to a limit counts as near it."""
    limit_tol_rad: float = 1e-5
    """Slack on the limits (libraries store float32)."""
    planted_height_m: float = 0.025
    planted_vz_m_per_s: float = 0.05
    planted_slide_m_per_s: float = 0.3
    planted_min_s: float = 0.1
    start_window_s: float = 0.2
    """Window at the start of a clip whose peak keypoint speed is reported separately."""


def is_agile(name: str, captions: tuple[str, ...] | list[str]) -> bool:
    """True when the clip's name or a caption names a kick or a jump (see :data:`AGILE_WORDS`)."""
    text = " ".join([name.replace("_", " "), *captions]).lower()
    return any(word in AGILE_WORDS for word in re.findall(r"[a-z]+", text))


def zmp_from_wrench(force_w: np.ndarray, torque_w: np.ndarray, point_w: np.ndarray) -> np.ndarray:
    """ZMP (..., 2) on the floor z = 0 of the external wrench (force, torque about ``point_w``).

    The moment about a floor point z is tau + (p - z) x F; its horizontal part vanishes at
    z_x = p_x - (tau_y + p_z F_x) / F_z and z_y = p_y + (tau_x - p_z F_y) / F_z.
    Where F_z <= 0 (nothing pushes up, e.g. free fall) the ZMP is undefined: NaN.
    """
    fz = force_w[..., 2]
    ok = fz > 1e-9
    safe = np.where(ok, fz, 1.0)
    zx = point_w[..., 0] - (torque_w[..., 1] + point_w[..., 2] * force_w[..., 0]) / safe
    zy = point_w[..., 1] + (torque_w[..., 0] - point_w[..., 2] * force_w[..., 1]) / safe
    return np.where(ok[..., None], np.stack([zx, zy], -1), np.nan)


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    u = np.clip(np.sum((p - a) * ab, -1) / np.maximum(np.sum(ab * ab, -1), 1e-18), 0.0, 1.0)
    return np.linalg.norm(p - (a + u[..., None] * ab), axis=-1)


def polygon_margin(points_xy: np.ndarray, p_xy: np.ndarray) -> float:
    """Signed distance (m) of ``p_xy`` to the convex hull of ``points_xy``: positive inside
    (distance to the nearest edge), negative outside (minus the distance to the hull).

    A degenerate hull (one point, or collinear points: a foot on its toe line) has no inside;
    the margin is minus the distance to the point or segment.
    """
    pts = np.asarray(points_xy, dtype=np.float64).reshape(-1, 2)
    p = np.asarray(p_xy, dtype=np.float64)
    if pts.shape[0] == 0 or not np.all(np.isfinite(p)):
        return float("-inf")
    try:
        hull = ConvexHull(pts)
    except (QhullError, ValueError):
        # collinear: the farthest pair spans the segment
        d = pts[:, None] - pts[None]
        i, j = np.unravel_index(np.argmax(np.sum(d * d, -1)), (len(pts), len(pts)))
        return -float(_segment_distance(p, pts[i], pts[j]))
    verts = pts[hull.vertices]
    edge = _segment_distance(p, verts, np.roll(verts, -1, axis=0)).min()
    inside = np.all(hull.equations[:, :2] @ p + hull.equations[:, 2] <= 1e-12)
    return float(edge if inside else -edge)


def planted_mask(height_m: np.ndarray, vz_m_per_s: np.ndarray, slide_m_per_s: np.ndarray,
                 fps: float, cfg: CheckCfg) -> np.ndarray:
    """(T,) frames where a foot is planted: low, still vertically, slow horizontally, for at
    least ``cfg.planted_min_s`` in a row."""
    cand = ((height_m < cfg.planted_height_m) & (np.abs(vz_m_per_s) < cfg.planted_vz_m_per_s)
            & (slide_m_per_s < cfg.planted_slide_m_per_s))
    run = max(1, int(round(cfg.planted_min_s * fps)))
    # an opening removes every run shorter than the structuring element
    return binary_opening(cand, structure=np.ones(run, dtype=bool)) if run > 1 else cand


def feet_on_floor(soles_z: np.ndarray, fps: float, cfg: CheckCfg) -> np.ndarray:
    """(T,) frames with some foot on the floor: its lowest sole point (``soles_z`` (T, 2, P)) is
    below ``cfg.touch_tol_m`` and not falling faster than ``cfg.arrive_m_per_s`` since the frame
    before."""
    low = soles_z.min(axis=2)
    fall = np.zeros_like(low)
    fall[1:] = (low[:-1] - low[1:]) * fps
    return np.any((low < cfg.touch_tol_m) & (fall < cfg.arrive_m_per_s), axis=1)


def _differentiate(qpos: np.ndarray, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """qvel and qacc (T, nv) by central differences of the tangent steps (ends held)."""
    mid = difference_qpos(qpos) * fps
    qvel = np.empty((qpos.shape[0], mid.shape[1]))
    qvel[1:-1] = 0.5 * (mid[1:] + mid[:-1])
    qvel[0], qvel[-1] = mid[0], mid[-1]
    qacc = np.zeros_like(qvel)
    if mid.shape[0] > 1:
        qacc[1:-1] = (mid[1:] - mid[:-1]) * fps
        qacc[0], qacc[-1] = qacc[1], qacc[-2]
    return qvel, qacc


class FeasibilityChecker:
    """Checks clips on one G1 model (27 or 29 DoF); reusable across clips."""

    def __init__(self, num_dof: int = 27, cfg: CheckCfg | None = None) -> None:
        from lwbc.robot.g1 import FOOT_BODIES, build_g1_model, make_g1_cfg

        self.cfg = cfg or CheckCfg()
        self.model = build_g1_model(make_g1_cfg(num_dof, visuals=False))
        self.model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.lower, self.upper = m.jnt_range[1:, 0].copy(), m.jnt_range[1:, 1].copy()
        self.joint_names = tuple(m.joint(i).name for i in range(1, m.njnt))
        self.foot_geoms = [np.array([g for g in range(m.ngeom) if m.geom_bodyid[g] == m.body(b).id
                                     and m.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE]) for b in FOOT_BODIES]

    def _dynamics(self, qpos: np.ndarray, fps: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """ZMP (T, 2), sole points (T, 2, P, 3) and the vertical floor force as a share of the
        body weight (T,) of every frame."""
        return self._inverse(qpos, fps)[:3]

    def _inverse(self, qpos: np.ndarray, fps: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`_dynamics` and the centre of mass (T, 3) of every frame."""
        m, d = self.model, self.data
        qvel, qacc = _differentiate(qpos, fps)
        geoms = np.concatenate(self.foot_geoms)
        num = qpos.shape[0]
        wrench, base_pos, base_rot = np.empty((num, 6)), np.empty((num, 3)), np.empty((num, 3, 3))
        centre, axis = np.empty((num, geoms.size, 3)), np.empty((num, geoms.size, 3))
        com = np.empty((num, 3))
        for t in range(num):
            d.qpos[:], d.qvel[:], d.qacc[:] = qpos[t], qvel[t], qacc[t]
            mujoco.mj_inverse(m, d)
            wrench[t] = d.qfrc_inverse[:6]
            base_pos[t], base_rot[t] = d.xpos[1], d.xmat[1].reshape(3, 3)
            centre[t], axis[t] = d.geom_xpos[geoms], d.geom_xmat[geoms][:, 2::3]
            com[t] = d.subtree_com[1]
        torque_w = np.einsum("tij,tj->ti", base_rot, wrench[:, 3:])
        zmp = zmp_from_wrench(wrench[:, :3], torque_w, base_pos)
        size = m.geom_size[geoms]
        half = axis * size[None, :, 1:2]
        ends = np.concatenate([centre + half, centre - half], axis=1)
        ends[..., 2] -= np.tile(size[:, 0], 2)
        side = np.tile(np.repeat([0, 1], [len(g) for g in self.foot_geoms]), 2)
        weight = float(m.body_subtreemass[1]) * -float(m.opt.gravity[2])
        soles = np.stack([ends[:, side == 0], ends[:, side == 1]], axis=1)
        return zmp, soles, wrench[:, 2] / weight, com

    def support(self, qpos: np.ndarray, fps: float) -> dict[str, np.ndarray]:
        """What the verdict's ZMP rule sees, frame by frame: ``zmp`` (T, 2), ``soles`` (T, 2, P, 3),
        ``touching`` (T, 2, P) sole points in the support polygon, ``flight`` (T,) frames left out,
        ``margin_m`` (T,) signed ZMP margin (NaN in flight), ``com_w`` (T, 3) and ``load`` (T,)."""
        cfg = self.cfg
        zmp, soles, load, com = self._inverse(qpos, fps)
        touching = soles[..., 2] < cfg.contact_tol_m
        flight = ~feet_on_floor(soles[..., 2], fps, cfg) | (load < cfg.unloaded_share)
        margin = np.full(qpos.shape[0], np.nan)
        for t in np.nonzero(~flight)[0]:
            margin[t] = polygon_margin(soles[t][touching[t]][:, :2], zmp[t])
        return {"zmp": zmp, "soles": soles, "touching": touching, "flight": flight, "margin_m": margin,
                "com_w": com, "load": load}

    def check_clip(self, clip: MotionClip) -> dict:
        """The feasibility report of one clip (see the module notes), with its verdict."""
        cfg, fps = self.cfg, clip.fps
        qpos = np.concatenate([clip.root_pos_w, clip.root_quat_wxyz, clip.joint_pos], axis=1).astype(np.float64)
        bad = ~np.isfinite(qpos).all(axis=1) | ~np.isfinite(clip.keypoint_pos_w).reshape(clip.num_frames, -1).all(1)
        if bad.any():
            raise LwbcError(f"clip {clip.name!r}: non-finite joint or root values at frame {int(np.argmax(bad))} "
                            "(NaN or infinite); rebuild the library")
        if qpos.shape[1] != self.model.nq:
            raise LwbcError(f"clip {clip.name!r}: {qpos.shape[1] - 7} joints, the checker's G1 has {self.model.nq - 7}")
        qpos[:, 3:7] /= np.linalg.norm(qpos[:, 3:7], axis=1, keepdims=True)
        sup = self.support(qpos, fps)
        soles, flight = sup["soles"], sup["flight"]
        supported = sup["margin_m"][~flight]
        inside = float(np.mean(supported > 0.0)) if supported.size else 1.0
        # a supported frame whose floor force points down has no ZMP: it counts as outside
        finite = supported[np.isfinite(supported)]

        joints = clip.joint_pos.astype(np.float64)
        speed = np.abs(np.diff(joints, axis=0)) * fps
        t_peak, j_peak = np.unravel_index(int(np.argmax(speed)), speed.shape) if speed.size else (0, 0)
        lo, hi = self.lower, self.upper
        violations = int(np.sum((joints < lo - cfg.limit_tol_rad) | (joints > hi + cfg.limit_tol_rad)))
        near = np.any((joints < lo + cfg.near_limit_rad) | (joints > hi - cfg.near_limit_rad), axis=1)

        floats, slides = [], []
        num = clip.num_frames
        for side in range(2):
            pts = soles[:, side]
            idx = np.argmin(pts[:-1, :, 2], axis=1)
            rows = np.arange(num - 1)
            step = (pts[rows + 1, idx] - pts[rows, idx]) * fps
            height = pts[rows, idx, 2]
            slide = np.linalg.norm(step[:, :2], axis=1)
            planted = planted_mask(height, step[:, 2], slide, fps, cfg)
            floats.append(height[planted])
            slides.append(slide[planted])
        float_m, slide_m = np.concatenate(floats), np.concatenate(slides)

        step_m = np.linalg.norm(np.diff(clip.keypoint_pos_w.astype(np.float64), axis=0), axis=-1)
        keypoint_speed = step_m.max(axis=1) * fps
        start = max(1, int(round(cfg.start_window_s * fps)))
        agile = is_agile(clip.name, clip.captions)
        report = {
            "clip": clip.name, "difficulty": clip.difficulty, "agile": agile, "num_frames": num,
            "flight_share": float(flight.mean()),
            "zmp_inside_share": inside,
            "zmp_worst_margin_mm": float(1000.0 * np.min(finite)) if finite.size else None,
            "zmp_undefined_share": float(np.mean(~np.isfinite(supported))) if supported.size else 0.0,
            "peak_joint_speed_rad_per_s": float(speed.max()) if speed.size else 0.0,
            "peak_joint_speed_joint": self.joint_names[int(j_peak)],
            "peak_joint_speed_t_s": float((t_peak + 0.5) / fps),
            "near_limit_share": float(near.mean()),
            "limit_violations": violations,
            "stance_slide_mean_m_per_s": float(slide_m.mean()) if slide_m.size else 0.0,
            "stance_slide_max_m_per_s": float(slide_m.max()) if slide_m.size else 0.0,
            "stance_float_max_mm": float(1000.0 * max(0.0, float_m.max())) if float_m.size else 0.0,
            "planted_share": float(float_m.size / (2 * max(num - 1, 1))),
            "peak_keypoint_speed_m_per_s": float(keypoint_speed.max()),
            "start_keypoint_speed_m_per_s": float(keypoint_speed[:start].max()),
        }
        report["failed"] = verdict_failures(report, cfg)
        report["feasible"] = not report["failed"]
        return report

    def series(self, clip: MotionClip) -> dict[str, np.ndarray]:
        """Per-frame ZMP margin (m, NaN in flight), peak joint speed and lowest sole heights, for plots."""
        qpos = np.concatenate([clip.root_pos_w, clip.root_quat_wxyz, clip.joint_pos], axis=1).astype(np.float64)
        zmp, soles, load = self._dynamics(qpos, clip.fps)
        touching = soles[..., 2] < self.cfg.contact_tol_m
        supported = feet_on_floor(soles[..., 2], clip.fps, self.cfg) & (load >= self.cfg.unloaded_share)
        margin = np.array([polygon_margin(soles[t][touching[t]][:, :2], zmp[t]) if supported[t] else np.nan
                           for t in range(clip.num_frames)])
        speed = np.abs(np.diff(clip.joint_pos.astype(np.float64), axis=0)).max(axis=1) * clip.fps
        return {"t_s": np.arange(clip.num_frames) / clip.fps, "zmp_margin_m": margin,
                "joint_speed_rad_per_s": np.r_[speed, speed[-1:]], "sole_low_z_m": soles[..., 2].min(axis=2)}


def joint_speed_limit(report: dict, cfg: CheckCfg) -> float:
    """The peak joint speed allowed for a clip (agile clips get the higher limit)."""
    return cfg.max_joint_speed_agile_rad_per_s if report["agile"] else cfg.max_joint_speed_rad_per_s


def verdict_failures(report: dict, cfg: CheckCfg) -> list[str]:
    """The thresholds a clip's report breaks, each named with its value (empty: feasible)."""
    out = []
    if report["zmp_inside_share"] < cfg.min_zmp_inside_share:
        out.append(f"zmp inside support {100 * report['zmp_inside_share']:.1f} % "
                   f"< {100 * cfg.min_zmp_inside_share:g} %")
    limit = joint_speed_limit(report, cfg)
    if report["peak_joint_speed_rad_per_s"] > limit:
        out.append(f"peak joint speed {report['peak_joint_speed_rad_per_s']:.1f} rad/s > {limit:g} "
                   f"({report['peak_joint_speed_joint']} at {report['peak_joint_speed_t_s']:.2f} s)")
    if report["limit_violations"] > cfg.max_limit_violations:
        out.append(f"{report['limit_violations']} joint-limit violations > {cfg.max_limit_violations}")
    if report["stance_float_max_mm"] > cfg.max_float_mm:
        out.append(f"stance-foot float {report['stance_float_max_mm']:.1f} mm > {cfg.max_float_mm:g} mm")
    return out


def thresholds(cfg: CheckCfg) -> dict:
    """The verdict's thresholds, JSON-ready with unit-suffixed keys."""
    return {"min_zmp_inside_share": cfg.min_zmp_inside_share,
            "max_joint_speed_rad_per_s": cfg.max_joint_speed_rad_per_s,
            "max_joint_speed_agile_rad_per_s": cfg.max_joint_speed_agile_rad_per_s,
            "max_limit_violations": cfg.max_limit_violations, "max_float_mm": cfg.max_float_mm,
            "contact_tol_mm": 1000.0 * cfg.contact_tol_m, "near_limit_rad": cfg.near_limit_rad}


def check_library(library: MotionLibrary, cfg: CheckCfg | None = None) -> list[dict]:
    """Feasibility reports of every clip of a library, in library order."""
    checker = FeasibilityChecker(library.num_dof, cfg)
    return [checker.check_clip(c) for c in library.clips]

