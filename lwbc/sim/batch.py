"""N independent G1 worlds stepped together with ``mujoco.rollout``.

One control step holds the PD targets for ``substeps`` physics steps. The stepping machinery
is MuJoCo's own thread pool (:class:`~lwbc.sim.stepper.RolloutStepper`), so nothing in a
control step loops over worlds in Python. ``lwbc bench env`` measures it against a
``concurrent.futures`` pool calling ``mj_step(m, d, nstep=4)`` per world and against
``mujoco.batch.Batch``; on the development machine the rollout pool was the fastest or tied,
and it needs no per-world Python calls to gather the state.

The state arrays describe the state *after* the step. Sensor quantities (keypoints, foot
velocities, contact forces) and the actuator torques are the ones MuJoCo computed in the last
substep, i.e. at the state one physics step (5 ms) earlier; ``sensor_base_pos_w`` is the pelvis
at that instant, and body-frame keypoints use the base pose of that same instant, so they are a
consistent rigid-body quantity.

Same seed, same trajectories, for any thread count (see :mod:`lwbc.sim.stepper`).

Failures (a NaN/Inf state, or a MuJoCo warning, which makes the rollout stop early or reset
the world itself) are detected per world; the world is reset to home, counted, and reported
in :class:`StepInfo`. A world whose state is non-finite before a step (written from outside)
is reset before stepping.
"""

from __future__ import annotations

import copy

import mujoco
import numpy as np

from lwbc.errors import LwbcError
from lwbc.robot.g1 import ROOT_BODY, build_g1_model
from lwbc.robot.sensors import sensor_index
from lwbc.math import quat_to_rotmat
from lwbc.sim.observations import to_base_frame
from lwbc.sim.randomization import PushScheduler, apply_world_params, sample_reset, sample_world_params, term_rngs
from lwbc.sim.stepper import (  # SimCfg, StepInfo, make_sim_cfg, available_cores: re-exported for callers
    CONTROL_SPEC, FULL_STATE, RolloutStepper, SimCfg, StepInfo, available_cores, forward_world, make_sim_cfg,
    pack_snapshot, unpack_snapshot,
)
from lwbc.sim.state_views import SimStateViews


class BatchedSim(SimStateViews):
    """N G1 worlds with per-world parameters, resets, pushes and vectorised state arrays."""

    def __init__(self, cfg: SimCfg) -> None:
        self.cfg = cfg
        self.num_envs = n = cfg.num_envs
        self.base_model = base = build_g1_model(cfg.g1)
        self.physics_dt_s = float(base.opt.timestep)
        # from the model's own timestep: an external model (sim2sim) may run its physics at another rate
        self.substeps = max(1, int(round(1.0 / (cfg.g1.control_hz * self.physics_dt_s))))
        self.dt_s = self.physics_dt_s * self.substeps
        self.num_actions = base.nu
        self._nq, self._nv = base.nq, base.nv
        home = base.key("home")
        self.home_qpos = base.key_qpos[home.id].copy()
        self.home_joint_pos = self.home_qpos[7:].copy()
        self._sensors = sensor_index(base)
        self._pelvis = base.body(ROOT_BODY).id
        self._kp, self._kd = base.actuator_gainprm[:, 0].copy(), -base.actuator_biasprm[:, 2].copy()
        self._force_lo, self._force_hi = base.actuator_forcerange[:, 0].copy(), base.actuator_forcerange[:, 1].copy()
        self.joint_lower_rad = base.jnt_range[base.actuator_trnid[:, 0], 0].copy()
        """(nu,) lower joint limits, actuator order."""
        self.joint_upper_rad = base.jnt_range[base.actuator_trnid[:, 0], 1].copy()
        """(nu,) upper joint limits, actuator order."""
        self._joint_lo, self._joint_hi = self.joint_lower_rad, self.joint_upper_rad  # older callers

        self._rngs = term_rngs(cfg.seed)
        rand = cfg.randomization
        self.models = [copy.copy(base) for _ in range(n)]
        self.params = sample_world_params(rand, base, n, self._rngs)
        apply_world_params(rand, base, self.models, self.params)
        self._feet = self.params.foot_geom_ids
        self._pushes = PushScheduler(rand, n, self._rngs["push"])
        self.stepper = RolloutStepper(self.models, cfg.num_threads, self.substeps)
        self._scratch = mujoco.MjData(base)

        nstate = mujoco.mj_stateSize(base, FULL_STATE)
        self.state = np.zeros((n, nstate))
        """(N, nstate) full physics state (time, qpos, qvel, ...); the next step starts here."""
        self._state_prev = np.zeros((n, nstate))  # the instant the sensors describe
        self.sensordata = np.zeros((n, base.nsensordata))
        self._control = np.zeros((n, self.substeps, mujoco.mj_stateSize(base, CONTROL_SPEC)))
        self.base_force_w = np.zeros((n, 3))
        """(N, 3) constant external force on the pelvis (N), world frame."""
        self.base_torque_w = np.zeros((n, 3))
        """(N, 3) constant external torque on the pelvis (N m), world frame (reset-randomised)."""
        self.last_targets = np.tile(self.home_joint_pos, (n, 1))
        """(N, nu) absolute PD targets commanded in the last step (before calibration offsets)."""
        self.failures = np.zeros(n, dtype=np.int64)
        """(N,) failures per world since construction."""
        self.push_count = np.zeros(n, dtype=np.int64)
        """(N,) scheduled pushes per world since construction (resets do not clear it)."""
        self.failures_total = 0
        self._frames: dict[str, np.ndarray] | None = None
        self.reset(np.arange(n))

    # -- state views -------------------------------------------------------------------------
    @property
    def time_s(self) -> np.ndarray:
        """(N,) simulated time since each world's last reset."""
        return self.state[:, 0]

    @property
    def qpos(self) -> np.ndarray:
        """(N, nq) writable view; a write takes effect at the next step."""
        return self.state[:, 1:1 + self._nq]

    @property
    def qvel(self) -> np.ndarray:
        """(N, nv) writable view (free joint: linear part world frame, angular part base frame)."""
        return self.state[:, 1 + self._nq:1 + self._nq + self._nv]

    @property
    def rollout_control(self) -> np.ndarray:
        """(N, substeps, ncontrol) controls of the last step: PD targets plus calibration offsets,
        then the ``xfrc_applied`` rows holding the pelvis wrench (MuJoCo's ``mjSTATE_CTRL |
        mjSTATE_XFRC_APPLIED`` layout)."""
        return self._control

    # -- reset -------------------------------------------------------------------------------
    def _world_ids(self, world_ids: object) -> np.ndarray:
        ids = np.atleast_1d(np.asarray(world_ids))
        if ids.dtype == bool:
            ids = np.flatnonzero(ids)
        if ids.ndim != 1 or (ids.size and not np.issubdtype(ids.dtype, np.integer)):
            raise LwbcError(f"world ids must be a 1-D list of integers, got {world_ids!r}")
        if ids.size and (ids.min() < 0 or ids.max() >= self.num_envs or len(np.unique(ids)) != ids.size):
            raise LwbcError(f"world ids must be unique and in [0, {self.num_envs - 1}], got {ids.tolist()}")
        return ids.astype(np.int64)

    def reset(self, world_ids: object, qpos: np.ndarray | None = None, qvel: np.ndarray | None = None,
              refresh: bool = True) -> None:
        """Reset worlds to home (with reset randomisation) or to a given (k, nq) / (k, nv) state.

        Home resets scale the home joint angles, draw base velocities and lower the pelvis
        until the lowest sole point touches the ground. Given states are kept as they are,
        plus the base and joint velocity draws (the joint scale is defined on the home pose
        only). Every reset draws a new base torque and restarts the clock; the push schedule runs
        on regardless (:class:`~lwbc.sim.randomization.PushScheduler`: a reset neither delays nor
        cancels the next push). ``refresh=False`` skips rebuilding the state arrays (for callers
        that step right after).
        """
        ids = self._world_ids(world_ids)
        k, nu = len(ids), self.num_actions
        if k == 0:
            return
        home = qpos is None
        draw = sample_reset(self.cfg.randomization, self._rngs, k, nu, home)
        if home:
            q = np.tile(self.home_qpos, (k, 1))
            q[:, 7:] = np.clip(self.home_joint_pos * draw.joint_pos_scale, self._joint_lo, self._joint_hi)
        else:
            q = self._rows(qpos, k, self._nq, "qpos")
        v = np.zeros((k, self._nv)) if qvel is None else self._rows(qvel, k, self._nv, "qvel").copy()
        rot = quat_to_rotmat(q[:, 3:7] / np.linalg.norm(q[:, 3:7], axis=1, keepdims=True))
        v[:, :3] += draw.base_lin_vel_w
        v[:, 3:6] += to_base_frame(rot, draw.base_ang_vel_w)
        v[:, 6:] += draw.joint_vel
        self.state[ids] = 0.0
        self.qpos[ids] = q
        self.qvel[ids] = v
        self.base_torque_w[ids] = draw.base_torque_w
        self.base_force_w[ids] = 0.0
        self._write_wrench(ids)
        self.last_targets[ids] = self.home_joint_pos
        self._control[ids, :, :nu] = (self.home_joint_pos + self.params.joint_offset_rad[ids])[:, None, :]
        self._forward(ids, place_on_ground=home)
        if refresh:
            self._refresh()

    def teleport(self, world_ids: object, qpos: np.ndarray, qvel: np.ndarray) -> None:
        """Put worlds into exactly the given (k, nq) / (k, nv) state (kinematic playback): unlike :meth:`reset`
        nothing is drawn and clock, wrench, targets and push schedule are kept; sensors are recomputed there."""
        ids = self._world_ids(world_ids)
        if len(ids) == 0:
            return
        self.qpos[ids] = self._rows(qpos, len(ids), self._nq, "qpos")
        self.qvel[ids] = self._rows(qvel, len(ids), self._nv, "qvel")
        self._forward(ids, place_on_ground=False)
        self._refresh()

    def _rows(self, value: np.ndarray, k: int, width: int, name: str) -> np.ndarray:
        arr = np.asarray(value, dtype=np.float64)
        arr = arr[None, :] if arr.ndim == 1 else arr
        if arr.shape != (k, width):
            raise LwbcError(f"{name} must be ({k}, {width}) for {k} worlds, got {np.shape(value)}")
        return arr

    def _forward(self, ids: np.ndarray, place_on_ground: bool) -> None:
        """Sensors (and optionally ground placement) for freshly reset worlds, one world at a time."""
        ctrl = self.last_targets + self.params.joint_offset_rad
        feet = self._feet if place_on_ground else None
        for w in ids:
            self.sensordata[w] = forward_world(self.models[w], self._scratch, self.state[w], ctrl[w], self._pelvis,
                                               self.base_force_w[w], self.base_torque_w[w], feet)
        self._state_prev[ids] = self.state[ids]

    def _write_wrench(self, ids: np.ndarray) -> None:
        """Hold the external wrench on the pelvis in every substep's ``xfrc_applied``."""
        nu = self.num_actions
        start = nu + 6 * self._pelvis
        self._control[ids, :, start:start + 3] = self.base_force_w[ids, None, :]
        self._control[ids, :, start + 3:start + 6] = self.base_torque_w[ids, None, :]

    def set_base_wrench(self, world_ids: object, force_w: np.ndarray, torque_w: np.ndarray) -> None:
        """Hold a constant (k, 3) force and torque (world frame) on the pelvis until the next reset."""
        ids = self._world_ids(world_ids)
        self.base_force_w[ids] = self._rows(force_w, len(ids), 3, "force_w")
        self.base_torque_w[ids] = self._rows(torque_w, len(ids), 3, "torque_w")
        self._write_wrench(ids)

    def push(self, world_ids: object, delta_vel_w: np.ndarray) -> None:
        """Change the base linear velocity of the given worlds by (k, 3) ``delta_vel_w`` now."""
        ids = self._world_ids(world_ids)
        self.qvel[ids, :3] += self._rows(delta_vel_w, len(ids), 3, "delta_vel_w")
        self._refresh()

    # -- step --------------------------------------------------------------------------------
    def step(self, targets_rad: np.ndarray) -> StepInfo:
        """Hold (N, nu) absolute joint targets for one control step; reset failed worlds; push."""
        n, nu = self.num_envs, self.num_actions
        targets = np.asarray(targets_rad, dtype=np.float64)
        if targets.shape != (n, nu):
            raise LwbcError(f"targets must be ({n}, {nu}) absolute joint angles, got {targets.shape}")
        if not np.isfinite(targets).all():
            bad = np.flatnonzero(~np.isfinite(targets).all(axis=1))
            raise LwbcError(f"targets contain NaN or Inf for worlds {bad[:10].tolist()}")
        failed = np.zeros(n, dtype=bool)
        broken = np.flatnonzero(~np.isfinite(self.state).all(axis=1))
        if len(broken):
            failed[broken] = True
            self._fail(broken)

        self._control[:, :, :nu] = (targets + self.params.joint_offset_rad)[:, None, :]
        self.last_targets[:] = targets
        t_end = self.state[:, 0] + (self.substeps - 0.5) * self.physics_dt_s
        self.stepper.advance(self.state, self._control)
        out = self.stepper.state_out
        sens = self.stepper.sensor_out[:, -1]
        # the sensors describe the state the last substep started from
        self._state_prev[:] = out[:, -2] if self.substeps > 1 else self.state
        self.state[:] = out[:, -1]
        self.sensordata[:] = sens
        # a MuJoCo warning stops the rollout early or resets the world's clock: time falls short
        bad = (self.state[:, 0] < t_end) | ~np.isfinite(self.state).all(axis=1) | ~np.isfinite(sens).all(axis=1)
        bad_ids = np.flatnonzero(bad)
        if len(bad_ids):
            failed[bad_ids] = True
            self._fail(bad_ids)

        due, delta = self._pushes.tick(self.dt_s)
        pushed = np.zeros(n, dtype=bool)
        push_delta = np.zeros((n, 3))
        if len(due):
            pushed[due] = True
            push_delta[due] = delta
            self.qvel[due, :3] += delta
            self.push_count[due] += 1
        self._refresh()
        return StepInfo(failed=failed, failures_total=self.failures_total, pushed=pushed,
                        push_delta_vel_w=push_delta)

    def _fail(self, ids: np.ndarray) -> None:
        self.failures[ids] += 1
        self.failures_total += len(ids)
        self.reset(ids, refresh=False)

    # -- exact resume ------------------------------------------------------------------------
    def _evolving_arrays(self) -> dict[str, np.ndarray]:
        """Every array that changes while stepping, by its snapshot key (views, not copies)."""
        return {"state": self.state, "state_prev": self._state_prev, "sensordata": self.sensordata,
                "control": self._control, "base_force_w": self.base_force_w, "base_torque_w": self.base_torque_w,
                "last_targets": self.last_targets, "failures": self.failures,
                "push_time_left_s": self._pushes.time_left_s, "push_count": self.push_count}

    def get_state(self) -> tuple[dict[str, np.ndarray], str]:
        """Everything that evolves while stepping: arrays, plus JSON (RNG states, counters).

        Startup parameters are not included: the same ``SimCfg`` draws them again identically.
        """
        return pack_snapshot(self._evolving_arrays(), self._rngs, self.failures_total, self.num_envs)

    def set_state(self, arrays: dict[str, np.ndarray], meta_json: str) -> None:
        """Restore what :meth:`get_state` returned, on a simulator built from the same config (states saved
        before ``push_count`` existed load with it at zero; their push countdown continues as it was)."""
        if "push_count" not in arrays:
            arrays = {**arrays, "push_count": np.zeros(self.num_envs, dtype=np.int64)}
        self.failures_total = unpack_snapshot(arrays, meta_json, self._evolving_arrays(), self._rngs, self.num_envs)
        self._refresh()

    def close(self) -> None:
        """Stop the worker threads."""
        self.stepper.close()

    def __enter__(self) -> BatchedSim:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


__all__ = ["BatchedSim", "RolloutStepper", "SimCfg", "StepInfo", "available_cores", "make_sim_cfg"]
