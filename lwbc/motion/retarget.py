"""Whole-sequence Levenberg-Marquardt retargeting of a human motion to the G1.

The problem (unknowns, cost, targets, residuals and their Jacobians) is set up in
:mod:`lwbc.motion.retarget_problem`. Each LM step solves

    (J^T J + lambda I + w_smooth S1^T S1 + w_accel S2^T S2) dq = -(J^T f + w_smooth S1^T d + w_accel S2^T a)

where J^T J is block-diagonal (one nv x nv block per frame) and the difference terms couple frames
up to two apart only through multiples of I, so the system is banded with half-bandwidth 2 nv and
is solved with
``scipy.linalg.solveh_banded`` (a banded Cholesky, see :mod:`lwbc.motion.lm`), never densely.
Joint angles are clipped to their limits after each step, and joints already pressed against a
limit by the gradient are held fixed for the step (otherwise the clipped step disagrees with the
LM model and gets rejected); lambda shrinks after an accepted step and grows after a rejected
one. The solve starts from the pelvis target pose with the joints at the home pose. After the
solve the base is lifted by any remaining sole penetration (millimetres).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import asdict, dataclass

import numpy as np
from scipy.spatial.transform import Rotation
from threadpoolctl import threadpool_limits

from lwbc.errors import LwbcError
from lwbc.motion.capture import CAPTURE_VERSION, CaptureCfg, condition_targets, is_captured, smooth_capture
from lwbc.motion.lm import SmoothedNormalSolver, difference_qpos, integrate_qpos, so3_log
from lwbc.motion.retarget_problem import Kinematics, RetargetCfg, RetargetProblem
from lwbc.motion.scaling import ORI_TARGETS, POS_TARGETS, RetargetTargets, make_targets, resample
from lwbc.motion.skeleton import HumanMotion
from lwbc.motion.warmstart import max_joint_step, sequential_guess
from lwbc.robot.joints import KEYPOINT_NAMES


@dataclass(frozen=True)
class RetargetResult:
    """A retargeted clip: robot configurations at ``fps`` and how well they match the targets."""

    qpos: np.ndarray
    """(T, nq) base position, base quaternion (w, x, y, z), joint angles in canonical order."""
    keypoint_pos_w: np.ndarray
    """(T, 7, 3) tracked keypoints of the robot, ``KEYPOINT_NAMES`` order."""
    targets: RetargetTargets
    fps: float
    stats: dict
    """Error statistics (see :meth:`G1Retargeter.statistics`)."""


class G1Retargeter(RetargetProblem):
    """Retargets canonical human motions to one G1 model (reusable across clips)."""

    def __init__(self, cfg: RetargetCfg | None = None) -> None:
        super().__init__(cfg)
        self._capture_solvers: dict[bool, G1Retargeter] = {}

    # -- solve -----------------------------------------------------------------------------------
    def initial_guess(self, targets: RetargetTargets) -> np.ndarray:
        """Base at the pelvis target (position and orientation), joints at the home pose."""
        qpos = np.tile(self.home_qpos, (targets.num_frames, 1))
        qpos[:, :3] = targets.pos_w[:, POS_TARGETS.index("pelvis")]
        quat = Rotation.from_matrix(targets.rot_w[:, ORI_TARGETS.index("pelvis")]).as_quat(scalar_first=True)
        qpos[:, 3:7] = quat
        return qpos

    def solve(self, targets: RetargetTargets, qpos0: np.ndarray | None = None,
              hold_base: bool = False) -> tuple[np.ndarray, dict]:
        """Levenberg-Marquardt over the whole sequence; returns (qpos, solver info). With
        ``hold_base`` the base pose stays at ``qpos0``'s and only the joints are solved."""
        cfg = self.cfg
        qpos = self.project(self.initial_guess(targets) if qpos0 is None else qpos0.copy())
        kin = self.kinematics(qpos, jacobians=True)
        f, err = self.residuals(kin, targets)
        cost0 = cost = self.cost(f, qpos)
        lam, iterations, rejected = cfg.lambda_init, 0, 0
        normal = SmoothedNormalSolver(qpos.shape[0], self.nv, cfg.w_smooth, cfg.w_accel)
        for _ in range(cfg.max_iterations):
            jac = self.data_jacobian(kin, targets, err)
            jtj = np.swapaxes(jac, 1, 2) @ jac
            grad = (np.swapaxes(jac, 1, 2) @ f[..., None])[..., 0]
            diff = difference_qpos(qpos)
            grad[:-1] -= cfg.w_smooth * diff
            grad[1:] += cfg.w_smooth * diff
            accel = cfg.w_accel * np.diff(diff, axis=0)
            grad[:-2] += accel
            grad[1:-1] -= 2.0 * accel
            grad[2:] += accel
            fixed = self.pressed_limits(qpos, grad)
            if hold_base:
                fixed[:, :6] = True
            accepted = False
            while lam <= cfg.lambda_max:
                step = normal.solve(jtj, -grad, lam, fixed)
                trial = self.project(integrate_qpos(qpos, step))
                f_trial, err_trial = self.residuals(self.kinematics(trial), targets)
                cost_trial = self.cost(f_trial, trial)
                if np.isfinite(cost_trial) and cost_trial < cost:
                    accepted = True
                    lam = max(lam * cfg.lambda_down, cfg.lambda_min)
                    break
                rejected += 1
                lam *= cfg.lambda_up
            if not accepted:
                break
            iterations += 1
            decrease = (cost - cost_trial) / max(cost, 1e-30)
            qpos, cost, f, err = trial, cost_trial, f_trial, err_trial
            if decrease < cfg.rel_tol:
                break
            kin = self.kinematics(qpos, jacobians=True)
        if not np.all(np.isfinite(qpos)):
            raise LwbcError("retargeting diverged (non-finite configuration)")
        return qpos, {"iterations": iterations, "rejected_steps": rejected, "initial_cost": cost0,
                      "final_cost": cost, "final_lambda": lam}

    def retarget(self, motion: HumanMotion) -> RetargetResult:
        """Resample, scale, solve, lift out of the floor and measure one motion.

        Runs with one BLAS thread: the linear algebra is thousands of tiny per-frame products,
        where a thread pool only adds synchronisation (and fights other processes for cores).
        """
        with threadpool_limits(1):
            return self._retarget(motion)

    def capture_solver(self, floor: bool = False) -> G1Retargeter:
        """The solver of captured clips: this one with the capture settings' weights, with or
        without the floor term (each built once)."""
        if floor not in self._capture_solvers:
            capture = self.cfg.capture or CaptureCfg()
            self._capture_solvers[floor] = G1Retargeter(dataclasses.replace(
                self.cfg, w_accel=capture.w_accel, w_hip_yaw=capture.w_hip_yaw,
                w_floor=capture.w_floor if floor else 0.0, capture=None))
        return self._capture_solvers[floor]

    def _retarget(self, motion: HumanMotion) -> RetargetResult:
        where = f"motion {motion.name!r}"
        start = time.perf_counter()
        capture = self.cfg.capture if is_captured(motion) else None
        source = motion.joints_w if capture is None else smooth_capture(motion.joints_w, motion.fps, capture)
        joints_w = resample(source, motion.fps, self.cfg.fps, where)
        human = make_targets(joints_w, self.skeleton, where, self.cfg.fps,
                             self.cfg.floor_window_s, self.cfg.floor_smooth_s)
        targets, solver = human, self
        if capture is not None:
            targets = condition_targets(human, joints_w, self.skeleton, self.cfg.fps, capture)
            solver = self.capture_solver()
        qpos, info = solver.solve(targets)
        if max_joint_step(qpos) * self.cfg.fps > self.cfg.flip_speed_rad_per_s:
            # a branch flip (see lwbc.motion.warmstart): solve again from a frame-by-frame guess
            again, info_again = solver.solve(targets, sequential_guess(solver, targets))
            # kept only if it removes most of the jump: a fast clip (a run) jumps for other reasons
            if max_joint_step(again) < 0.5 * max_joint_step(qpos):
                qpos, info = again, {**info_again, "warm_start": "sequential"}
        if capture is not None:
            info["capture_version"] = CAPTURE_VERSION
            if capture.w_floor > 0.0:
                # the floor term is stiff: it refines a solution that is already close, rather than
                # dominating the first steps from the home pose (whose feet may be deep in the floor)
                solver = self.capture_solver(floor=True)
                qpos, info_floor = solver.solve(targets, qpos)
                info["floor_iterations"] = info_floor["iterations"]
            if capture.balance:
                from lwbc.motion.capture_balance import balance_capture

                qpos, targets, balance_info = balance_capture(
                    solver, targets, qpos, capture.balance_iterations, capture.balance_margin_m,
                    base_hz=capture.balance_base_hz, model_hz=capture.balance_model_hz)
                info.update(balance_info)
        # The solved feet may dip a few millimetres below the floor (toe or heel of a pitched foot);
        # lifting the base by exactly the depth of penetration removes it without touching the joints.
        low = self.kinematics(qpos, feet=True).foot_low_z
        qpos[:, 2] += np.maximum(0.0, -low)
        kin = self.kinematics(qpos, feet=True)
        info["solve_s"] = time.perf_counter() - start
        # errors against the scaled human (before any conditioning), so they say how closely the
        # robot follows the person whatever was done to make the clip performable
        stats = self.statistics(qpos, kin, human, info)
        if capture is not None:
            nk = len(KEYPOINT_NAMES)
            stats["conditioned_keypoint_err_m"] = float(
                np.linalg.norm(kin.pos_w[:, :nk] - targets.pos_w[:, :nk], axis=-1).mean())
            stats["planted_share"] = float(targets.planted.mean())
        return RetargetResult(qpos=qpos, keypoint_pos_w=kin.pos_w[:, :len(KEYPOINT_NAMES)].copy(),
                              targets=targets, fps=self.cfg.fps, stats=stats)

    def statistics(self, qpos: np.ndarray, kin: Kinematics, targets: RetargetTargets, info: dict) -> dict:
        """Keypoint errors, joint-limit violations, floor penetration and stance-foot slide."""
        nk = len(KEYPOINT_NAMES)
        err_m = np.linalg.norm(kin.pos_w[:, :nk] - targets.pos_w[:, :nk], axis=-1)
        ori_err = np.linalg.norm(so3_log(kin.rot_w @ np.swapaxes(targets.rot_w, -1, -2)), axis=-1)
        joints = qpos[:, 7:]
        violations = int(np.sum((joints < self.lower - 1e-9) | (joints > self.upper + 1e-9)))
        slide = stance_foot_speed(kin.foot_points_w, targets.standing, self.cfg.fps, self.cfg.contact_height_m)
        return {
            "num_frames": int(qpos.shape[0]),
            "mean_keypoint_err_m": float(err_m.mean()),
            "max_keypoint_err_m": float(err_m.max()),
            "keypoint_err_m": {n: float(err_m[:, i].mean()) for i, n in enumerate(KEYPOINT_NAMES)},
            "mean_orientation_err_rad": {n: float(ori_err[:, i].mean()) for i, n in enumerate(ORI_TARGETS)},
            "joint_limit_violations": violations,
            "max_penetration_m": float(max(0.0, -kin.foot_low_z.min())),
            "mean_foot_slide_m_per_s": float(slide[np.isfinite(slide)].mean()) if np.isfinite(slide).any() else 0.0,
            "stance_fraction": float(np.isfinite(slide).mean()),
            "max_ground_offset_m": float(np.abs(targets.ground_offset_m).max()),
            "max_ground_lift_m": float(targets.ground_lift_m.max()),
            "scale": asdict(targets.scale),
            **info,
        }


def stance_foot_speed(foot_points_w: np.ndarray, standing: np.ndarray, fps: float,
                      contact_height_m: float) -> np.ndarray:
    """Horizontal speed (T-1, 2) of each stance foot's contact point, NaN where not in stance.

    A foot is in stance from t to t+1 when the source motion's foot is standing at both frames and
    the robot's lowest sole point at t (followed to t+1, one material point, so a heel-to-toe
    roll does not count as sliding) is below ``contact_height_m`` at both frames.
    """
    num = foot_points_w.shape[0]
    idx = np.argmin(foot_points_w[:-1, ..., 2], axis=2)
    t, s = np.meshgrid(np.arange(num - 1), np.arange(2), indexing="ij")
    now, nxt = foot_points_w[t, s, idx], foot_points_w[t + 1, s, idx]
    speed = np.linalg.norm(nxt[..., :2] - now[..., :2], axis=-1) * fps
    touching = (now[..., 2] < contact_height_m) & (nxt[..., 2] < contact_height_m)
    return np.where(touching & standing[:-1] & standing[1:], speed, np.nan)
