"""The least-squares problem of retargeting a human motion to the G1: its settings, the model
it is solved on, and the residuals and Jacobians that the Levenberg-Marquardt solve of
:mod:`lwbc.motion.retarget` minimises.

The unknowns are q_1..q_T, each the robot's full configuration: base position, base orientation
and the 27 (or 29) joint angles. Steps live in MuJoCo's tangent space (nv per frame): world-frame
base translation, a rotation-vector increment composed on the right of the current base
orientation (local frame, as ``mj_integratePos`` does) and joint-angle increments.

Cost (the paper's appendix, with per-target weights):

    sum_t  sum_k w_k ||x_k(q_t) - x*_k,t||^2                       positions (10 targets)
         + sum_k w_ori,k ||W_k,t log(R_k(q_t) R*_k,t^T)||^2         orientations (6 targets)
         + w_smooth sum_t ||q_{t+1} (-) q_t||^2                      smoothness
         + w_accel sum_t ||d_{t+1} - d_t||^2, d_t = q_{t+1} (-) q_t   acceleration (low-pass)

W is the identity except on the hands, where it down-weights the twist about the forearm when the
human arm is straight (the twist is unobservable then). Position and rotation Jacobians come from
``mj_jacSite`` on one MjData, frame by frame (``mj_kinematics`` + ``mj_comPos``); everything else
is vectorised over frames.

Position targets (weights): the 7 tracked keypoints (1.0), the pelvis origin (1.0) and the knees
(0.5, they fix the leg plane that feet alone leave free). Orientation targets: pelvis and torso
(0.05), feet (0.1), hands (0.02).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from lwbc.errors import LwbcError
from lwbc.motion.capture import CaptureCfg
from lwbc.motion.lm import difference_qpos, so3_left_jacobian_inv, so3_log
from lwbc.motion.robot_skeleton import measure_robot_skeleton
from lwbc.motion.scaling import ORI_TARGETS, POS_TARGETS, RetargetTargets
from lwbc.robot.g1 import build_g1_spec, make_g1_cfg
from lwbc.robot.joints import KEYPOINT_NAMES

SITE_OF_TARGET: dict[str, str] = {
    **{k: f"kp_{k}" for k in KEYPOINT_NAMES},
    "pelvis": "rt_pelvis", "left_knee": "rt_left_knee", "right_knee": "rt_right_knee",
}
"""The model site each target is matched to (``rt_*`` sites are added for retargeting only)."""


@dataclass(frozen=True)
class RetargetCfg:
    """Weights and solver settings of the retargeting."""

    num_dof: int = 27
    """Robot joints retargeted to: 27 (paper) or 29."""
    fps: float = 50.0
    """Output frame rate; the human motion is resampled to it (cubic spline) before solving."""
    w_keypoint: float = 1.0
    """Weight of the 7 tracked keypoints' position residuals."""
    w_pelvis: float = 10.0
    """Weight of the pelvis origin's position residual."""
    w_knee: float = 0.5
    """Weight of the knees' position residuals (they fix the leg plane the feet alone leave free)."""
    w_ori_pelvis: float = 1.0
    """w_ori of the pelvis orientation (rad^-2 relative to m^-2 of the positions)."""
    w_ori_torso: float = 1.0
    """w_ori of the torso orientation."""
    w_ori_foot: float = 0.1
    """w_ori of each foot (heading, pitch, and no roll so stance feet lie flat)."""
    w_ori_hand: float = 0.02
    """w_ori of each hand (forearm direction and, for bent arms, the twist)."""
    w_smooth: float = 0.02
    """Weight of the first-difference smoothness term between consecutive frames."""
    w_accel: float = 0.0
    """Weight of the second-difference term: a low-pass on the solution (about 8 Hz at 50 fps)
    that keeps frame-to-frame jitter of the residual errors out of the accelerations, which the
    ZMP and the torques of a tracking policy see amplified by fps^2."""
    w_hip_yaw: float = 0.0
    """Weight (rad^-2) of a prior pulling each hip yaw towards the human leg's twist, where the
    targets carry one (captured clips): without it a leg whose foot cannot be reached may rotate
    by a quarter turn about its own axis, either way, and flip between the two."""
    w_floor: float = 0.0
    """Weight (m^-2) of a one-sided penalty on sole points below the floor. Without it a swinging
    foot that the solve cannot hold at its few centimetres of clearance dips into the floor, and
    lifting the body out afterwards makes the stance foot float."""
    capture: CaptureCfg | None = field(default_factory=CaptureCfg)
    """Treatment of captured clips (:mod:`lwbc.motion.capture`); None retargets them like
    generated ones."""
    flip_speed_rad_per_s: float = 10.0
    """A joint faster than this after the solve (more than a performable clip allows) marks a
    possible branch flip; the clip is solved again from a frame-by-frame warm start."""
    max_iterations: int = 12
    """LM iterations at most (each one Jacobian evaluation)."""
    rel_tol: float = 1e-3
    """Stop when an accepted step lowers the cost by less than this fraction."""
    lambda_init: float = 1e-2
    lambda_down: float = 0.3
    lambda_up: float = 8.0
    lambda_min: float = 1e-7
    lambda_max: float = 1e4
    """Above this damping a step is given up as not improving (the solve has converged)."""
    floor_window_s: float = 1.0
    """Sliding window of the floor estimate (longer than any flight phase to keep)."""
    floor_smooth_s: float = 0.2
    """Gaussian smoothing (standard deviation) of the floor estimate."""
    contact_height_m: float = 0.02
    """A sole point below this height counts as touching the floor (foot-slide statistic)."""

    def __post_init__(self) -> None:
        if self.num_dof not in (27, 29):
            raise LwbcError(f"num_dof must be 27 or 29, got {self.num_dof}")
        if not self.fps > 0:
            raise LwbcError(f"fps must be positive, got {self.fps}")
        weights = [self.w_keypoint, self.w_pelvis, self.w_knee, self.w_ori_pelvis, self.w_ori_torso,
                   self.w_ori_foot, self.w_ori_hand, self.w_smooth, self.w_accel, self.w_hip_yaw, self.w_floor]
        if min(weights) < 0:
            raise LwbcError("retargeting weights must be non-negative")
        if self.max_iterations < 1:
            raise LwbcError(f"max_iterations must be at least 1, got {self.max_iterations}")
        if not (0 < self.lambda_down < 1 < self.lambda_up) or not (0 < self.lambda_init <= self.lambda_max):
            raise LwbcError("need 0 < lambda_down < 1 < lambda_up and 0 < lambda_init <= lambda_max")
        if self.floor_window_s < 0 or self.floor_smooth_s < 0:
            raise LwbcError("floor_window_s and floor_smooth_s must be non-negative")


def make_retarget_cfg(num_dof: int = 27, **overrides: object) -> RetargetCfg:
    """Return the default retargeting configuration, optionally with fields replaced."""
    return RetargetCfg(num_dof=num_dof, **overrides)  # type: ignore[arg-type]


def build_retarget_model(num_dof: int = 27) -> mujoco.MjModel:
    """The G1 model plus the ``rt_*`` sites the extra position targets need (no visuals)."""
    spec = build_g1_spec(make_g1_cfg(num_dof, visuals=False))
    spec.body("pelvis").add_site(name="rt_pelvis", pos=[0, 0, 0])
    for side in ("left", "right"):
        spec.body(f"{side}_knee_link").add_site(name=f"rt_{side}_knee", pos=[0, 0, 0])
    spec.compiler.fusestatic = True
    return spec.compile()


# --- kinematics ---------------------------------------------------------------------------------

@dataclass
class Kinematics:
    """Site positions/orientations for all frames, with Jacobians when requested."""

    pos_w: np.ndarray
    """(T, len(POS_TARGETS), 3)."""
    rot_w: np.ndarray
    """(T, len(ORI_TARGETS), 3, 3)."""
    jacp: np.ndarray | None = None
    """(T, len(POS_TARGETS), 3, nv) position Jacobians."""
    jacr: np.ndarray | None = None
    """(T, len(ORI_TARGETS), 3, nv) rotation Jacobians (world-frame angular velocity)."""
    foot_points_w: np.ndarray | None = None
    """(T, 2, K, 3) lowest points of the left and right sole capsules (ends, radius below)."""
    qpos: np.ndarray | None = None
    """(T, nq) the configurations evaluated (for the joint priors)."""
    foot_points_jac_z: np.ndarray | None = None
    """(T, 2, K, nv) vertical Jacobians of ``foot_points_w`` (for the floor term)."""

    @property
    def foot_low_z(self) -> np.ndarray:
        """(T,) height of the lowest sole point of either foot."""
        return self.foot_points_w[..., 2].min(axis=(1, 2))


class RetargetProblem:
    """The retargeting objective on one G1 model: forward kinematics of every frame, weighted
    residuals, their Jacobians and the total cost (the solver is :class:`lwbc.motion.retarget.G1Retargeter`)."""

    def __init__(self, cfg: RetargetCfg | None = None) -> None:
        self.cfg = cfg or RetargetCfg()
        self.model = build_retarget_model(self.cfg.num_dof)
        self.data = mujoco.MjData(self.model)
        self.skeleton = measure_robot_skeleton(self.model)
        m = self.model
        self.nq, self.nv = m.nq, m.nv
        self.joint_names = tuple(m.joint(i).name for i in range(1, m.njnt))
        self.lower, self.upper = m.jnt_range[1:, 0].copy(), m.jnt_range[1:, 1].copy()
        self.home_qpos = m.key_qpos[m.key("home").id].copy()
        self.pos_sites = np.array([m.site(SITE_OF_TARGET[n]).id for n in POS_TARGETS])
        self.ori_sites = np.array([m.site(SITE_OF_TARGET[n]).id for n in ORI_TARGETS])
        # One mj_jacSite call per distinct site, filling its position and/or rotation rows.
        self._jac_calls = [(int(sid), POS_TARGETS.index(n) if n in POS_TARGETS else -1,
                            ORI_TARGETS.index(n) if n in ORI_TARGETS else -1)
                           for n, sid in {n: m.site(SITE_OF_TARGET[n]).id
                                          for n in dict.fromkeys(POS_TARGETS + ORI_TARGETS)}.items()]
        c = self.cfg
        pos_w = {"pelvis": c.w_pelvis, "left_knee": c.w_knee, "right_knee": c.w_knee}
        self.sqrt_w_pos = np.sqrt([pos_w.get(n, c.w_keypoint) for n in POS_TARGETS])
        ori_w = {"pelvis": c.w_ori_pelvis, "torso": c.w_ori_torso}
        self.sqrt_w_ori = np.sqrt([ori_w.get(n, c.w_ori_foot if "foot" in n else c.w_ori_hand)
                                   for n in ORI_TARGETS])
        self.foot_geoms = np.array([
            [g for g in range(m.ngeom) if m.geom_bodyid[g] == m.body(f"{s}_ankle_roll_link").id
             and m.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE] for s in ("left", "right")])
        self.hip_yaw_joints = np.array([self.joint_names.index(f"{s}_hip_yaw_joint") for s in ("left", "right")])

    # -- evaluation ------------------------------------------------------------------------------
    def kinematics(self, qpos: np.ndarray, jacobians: bool = False, feet: bool | None = None) -> Kinematics:
        """Forward kinematics of every frame on one MjData (and ``mj_jacSite`` when asked).

        ``feet`` (default: when the floor term is on) adds the sole points, and with
        ``jacobians`` their vertical Jacobians.
        """
        m, d = self.model, self.data
        feet = self.cfg.w_floor > 0.0 if feet is None else feet
        num = qpos.shape[0]
        # Whole-array copies per frame (selection afterwards) cost less than fancy indexing.
        site_pos = np.empty((num, m.nsite, 3))
        site_mat = np.empty((num, m.nsite, 9))
        jacp = np.zeros((num, len(POS_TARGETS), 3, self.nv)) if jacobians else None
        jacr = np.zeros((num, len(ORI_TARGETS), 3, self.nv)) if jacobians else None
        geoms = self.foot_geoms.reshape(-1)
        centre = np.empty((num, geoms.size, 3)) if feet else None
        axis = np.empty((num, geoms.size, 3)) if feet else None
        floor_jac = jacobians and feet
        zjac = np.zeros((num, 2 * geoms.size, self.nv)) if floor_jac else None
        half_len = m.geom_size[geoms, 1]
        point_jac = np.zeros((3, self.nv))
        for t in range(num):
            d.qpos[:] = qpos[t]
            mujoco.mj_kinematics(m, d)
            site_pos[t] = d.site_xpos
            site_mat[t] = d.site_xmat
            if jacobians:
                mujoco.mj_comPos(m, d)
                for sid, ip, io in self._jac_calls:
                    mujoco.mj_jacSite(m, d, jacp[t, ip] if ip >= 0 else None,
                                      jacr[t, io] if io >= 0 else None, sid)
            if feet:
                centre[t] = d.geom_xpos[geoms]
                axis[t] = d.geom_xmat[geoms][:, 2::3]
            if floor_jac:
                # the lowest point of a capsule end's sphere moves vertically with the end's centre
                for k, g in enumerate(geoms):
                    for e, sign in enumerate((1.0, -1.0)):
                        mujoco.mj_jac(m, d, point_jac, None, centre[t, k] + sign * half_len[k] * axis[t, k],
                                      int(m.geom_bodyid[g]))
                        zjac[t, e * geoms.size + k] = point_jac[2]
        points = points_jac = None
        if feet:
            size = m.geom_size[geoms]
            half = axis * size[None, :, 1:2]
            points = np.concatenate([centre + half, centre - half], axis=1)
            points[..., 2] -= np.tile(size[:, 0], 2)
            side = np.tile(np.repeat([0, 1], self.foot_geoms.shape[1]), 2)
            points = np.stack([points[:, side == 0], points[:, side == 1]], axis=1)
            if floor_jac:
                points_jac = np.stack([zjac[:, side == 0], zjac[:, side == 1]], axis=1)
        rot = site_mat[:, self.ori_sites].reshape(num, -1, 3, 3)
        return Kinematics(site_pos[:, self.pos_sites], rot, jacp, jacr, points, qpos, points_jac)

    def _pos_weight(self, targets: RetargetTargets) -> np.ndarray:
        """sqrt(g w_k) per axis: (T, P, 3) or (1, P, 3), g the per-frame gain times the per-axis one."""
        w = self.sqrt_w_pos[None] if targets.pos_gain is None else self.sqrt_w_pos[None] * np.sqrt(targets.pos_gain)
        w = np.repeat(w[..., None], 3, axis=-1)
        return w if targets.pos_axis_gain is None else w * np.sqrt(targets.pos_axis_gain)[None]

    def _ori_weight(self, targets: RetargetTargets) -> np.ndarray:
        """sqrt(g w_ori) (I - (1 - c) a a^T): (T, O, 3, 3), g the per-frame gain."""
        a = targets.twist_axis_w
        proj = (1.0 - targets.twist_weight)[..., None, None] * (a[..., :, None] * a[..., None, :])
        gain = np.sqrt(targets.ori_gain)[..., None, None]
        return gain * self.sqrt_w_ori[None, :, None, None] * (np.eye(3) - proj)

    def _hip_yaw_prior(self, targets: RetargetTargets) -> bool:
        return self.cfg.w_hip_yaw > 0.0 and targets.hip_yaw_ref is not None

    def residuals(self, kin: Kinematics, targets: RetargetTargets) -> tuple[np.ndarray, np.ndarray]:
        """Weighted data residuals (T, 3P + 3O [+ 2 hip-yaw prior rows] [+ one row per sole point,
        its depth below the floor]) and the raw orientation log errors (T, O, 3)."""
        f_pos = self._pos_weight(targets) * (kin.pos_w - targets.pos_w)
        err = so3_log(kin.rot_w @ np.swapaxes(targets.rot_w, -1, -2))
        f_ori = (self._ori_weight(targets) @ err[..., None])[..., 0]
        num = f_pos.shape[0]
        parts = [f_pos.reshape(num, -1), f_ori.reshape(num, -1)]
        if self._hip_yaw_prior(targets):
            parts.append(np.sqrt(self.cfg.w_hip_yaw) * (kin.qpos[:, 7 + self.hip_yaw_joints] - targets.hip_yaw_ref))
        if self.cfg.w_floor > 0.0:
            below = np.minimum(kin.foot_points_w[..., 2], 0.0).reshape(num, -1)
            parts.append(np.sqrt(self.cfg.w_floor) * below)
        return np.concatenate(parts, axis=1), err

    def data_jacobian(self, kin: Kinematics, targets: RetargetTargets, err: np.ndarray) -> np.ndarray:
        """Jacobian (T, rows of :meth:`residuals`, nv) of :meth:`residuals` with respect to tangent steps."""
        num = kin.pos_w.shape[0]
        j_pos = self._pos_weight(targets)[..., None] * kin.jacp
        j_ori = self._ori_weight(targets) @ so3_left_jacobian_inv(err) @ kin.jacr
        parts = [j_pos.reshape(num, -1, self.nv), j_ori.reshape(num, -1, self.nv)]
        if self._hip_yaw_prior(targets):
            prior = np.zeros((num, len(self.hip_yaw_joints), self.nv))
            prior[:, np.arange(len(self.hip_yaw_joints)), 6 + self.hip_yaw_joints] = np.sqrt(self.cfg.w_hip_yaw)
            parts.append(prior)
        if self.cfg.w_floor > 0.0:
            below = (kin.foot_points_w[..., 2] < 0.0).reshape(num, -1, 1)
            parts.append(np.sqrt(self.cfg.w_floor) * below * kin.foot_points_jac_z.reshape(num, -1, self.nv))
        return np.concatenate(parts, axis=1)

    def cost(self, f_data: np.ndarray, qpos: np.ndarray) -> float:
        """Total objective: data residuals plus the smoothness term."""
        diff = difference_qpos(qpos)
        return float(np.sum(f_data**2) + self.cfg.w_smooth * np.sum(diff**2)
                     + self.cfg.w_accel * np.sum(np.diff(diff, axis=0) ** 2))

    def project(self, qpos: np.ndarray) -> np.ndarray:
        """Clip joint angles into their limits (in place) and return ``qpos``."""
        np.clip(qpos[:, 7:], self.lower, self.upper, out=qpos[:, 7:])
        return qpos

    def pressed_limits(self, qpos: np.ndarray, grad: np.ndarray) -> np.ndarray:
        """(T, nv) mask of joints at a limit whose descent direction points out of it.

        Holding them fixed for the step (instead of letting the projection clip them afterwards)
        keeps the LM model honest for the free unknowns, so steps are not rejected needlessly.
        """
        fixed = np.zeros(grad.shape, dtype=bool)
        joints, g = qpos[:, 7:], grad[:, 6:]
        tol = 1e-9
        fixed[:, 6:] = ((joints <= self.lower + tol) & (g > 0)) | ((joints >= self.upper - tol) & (g < 0))
        return fixed
