"""What the state of a batched simulator (:class:`lwbc.sim.batch.BatchedSim`) looks like to the
task and the policies: the per-world arrays snapshotted after every step, reset or push, the
base-frame quantities built from them on first use, and the observation vectors.

:class:`SimStateViews` is mixed into ``BatchedSim`` and reads its raw arrays (physics state,
the state at the sensor instant, sensor data, controls) and constants (gains, force limits,
home pose); it never steps or resets a world. Sensor quantities describe the state one physics
step before the current one (see :mod:`lwbc.sim.batch`), and body-frame keypoints use the base
pose of that same instant.
"""

from __future__ import annotations

import numpy as np

from lwbc.math import quat_to_rotmat
from lwbc.robot.sensors import SensorIndex
from lwbc.sim.observations import (
    build_privileged_obs, build_proprio_obs, build_teacher_state, projected_gravity, to_base_frame, to_world_frame,
)
from lwbc.sim.randomization import WorldParams


class SimStateViews:
    """Derived per-world arrays and observations of a batched simulator (a mixin of ``BatchedSim``)."""

    # the simulator's raw arrays and constants, set by BatchedSim (with its qpos / qvel views)
    num_envs: int
    num_actions: int
    physics_dt_s: float
    home_joint_pos: np.ndarray
    last_targets: np.ndarray
    base_force_w: np.ndarray
    base_torque_w: np.ndarray
    sensordata: np.ndarray
    params: WorldParams
    _nq: int
    _nv: int
    _state_prev: np.ndarray
    _control: np.ndarray
    _kp: np.ndarray
    _kd: np.ndarray
    _force_lo: np.ndarray
    _force_hi: np.ndarray
    _sensors: SensorIndex
    _frames: dict[str, np.ndarray] | None

    def _qvel_of(self, state: np.ndarray) -> np.ndarray:
        return state[:, 1 + self._nq:1 + self._nq + self._nv]

    def _refresh(self) -> None:
        """Snapshot the cheap per-world arrays; the frame-dependent ones are rebuilt on demand.

        All arrays describe the state as of the last step, reset or push (copies: later steps
        do not change arrays already handed out).
        """
        self._frames = None
        nq, nu, n = self._nq, self.num_actions, self.num_envs
        qpos, qvel = self.qpos, self.qvel
        prev_qpos, prev_qvel = self._state_prev[:, 1:1 + nq], self._qvel_of(self._state_prev)
        self.base_pos_w = qpos[:, :3].copy()
        """(N, 3) pelvis position, world frame."""
        self.base_quat_w = qpos[:, 3:7].copy()
        """(N, 4) pelvis orientation (w, x, y, z), base to world."""
        self.base_lin_vel_w = qvel[:, :3].copy()
        self.base_ang_vel_b = qvel[:, 3:6].copy()
        self.joint_pos = qpos[:, 7:].copy()
        """(N, nu) absolute joint angles."""
        self.joint_pos_rel = self.joint_pos - self.home_joint_pos
        self.joint_vel = qvel[:, 6:].copy()
        self.joint_acc = (self.joint_vel - prev_qvel[:, 6:]) / self.physics_dt_s
        """(N, nu) joint accelerations over the last physics step (0 right after a reset)."""
        # position actuators: force = kp (ctrl - q) - kd qdot, clipped; evaluated like MuJoCo
        # does in the last substep, from that substep's starting state
        torque = self._kp * (self._control[:, -1, :nu] - prev_qpos[:, 7:]) - self._kd * prev_qvel[:, 6:]
        self.actuator_torque = np.clip(torque, self._force_lo, self._force_hi)
        """(N, nu) joint torques of the last substep (N m)."""
        self.sensor_base_pos_w = prev_qpos[:, :3].copy()
        """(N, 3) pelvis position, world frame, at the sensor instant (one physics step before ``base_pos_w``)."""
        sd, si = self.sensordata, self._sensors
        self.keypoint_pos_w = sd[:, si.keypoint_pos_w].reshape(n, -1, 3)
        """(N, 7, 3) keypoint positions, world frame (at the sensor instant)."""
        self.foot_lin_vel_w = sd[:, si.foot_lin_vel_w].reshape(n, 2, 3)
        """(N, 2, 3) left/right foot keypoint velocities, world frame."""
        self.foot_contact_force = sd[:, si.foot_contact_force].copy()
        """(N, 2) left/right summed normal contact force under the soles (N)."""

    def _frame_arrays(self) -> dict[str, np.ndarray]:
        if self._frames is None:
            rot = quat_to_rotmat(self.base_quat_w)
            prev_qpos = self._state_prev[:, 1:1 + self._nq]
            rot_prev = quat_to_rotmat(prev_qpos[:, 3:7])
            self._frames = {
                "rot_wb": rot,
                "base_lin_vel_b": to_base_frame(rot, self.base_lin_vel_w),
                "base_ang_vel_w": to_world_frame(rot, self.base_ang_vel_b),
                "projected_gravity_b": projected_gravity(rot),
                "keypoint_pos_b": to_base_frame(rot_prev, self.keypoint_pos_w - self.sensor_base_pos_w[:, None, :]),
            }
        return self._frames

    @property
    def rot_wb(self) -> np.ndarray:
        """(N, 3, 3) base-to-world rotation matrices."""
        return self._frame_arrays()["rot_wb"]

    @property
    def base_lin_vel_b(self) -> np.ndarray:
        """(N, 3) pelvis linear velocity, base frame."""
        return self._frame_arrays()["base_lin_vel_b"]

    @property
    def base_ang_vel_w(self) -> np.ndarray:
        """(N, 3) pelvis angular velocity, world frame."""
        return self._frame_arrays()["base_ang_vel_w"]

    @property
    def projected_gravity_b(self) -> np.ndarray:
        """(N, 3) gravity direction in the base frame ((0, 0, -1) when upright)."""
        return self._frame_arrays()["projected_gravity_b"]

    @property
    def keypoint_pos_b(self) -> np.ndarray:
        """(N, 7, 3) keypoints in the base frame of the sensor instant."""
        return self._frame_arrays()["keypoint_pos_b"]

    # -- observations ------------------------------------------------------------------------
    def _last_action(self, last_action: np.ndarray | None) -> np.ndarray:
        return self.last_targets - self.home_joint_pos if last_action is None else np.asarray(last_action)

    def proprio_obs(self, last_action: np.ndarray | None = None) -> np.ndarray:
        """Student observation o_t (N, 90); ``last_action`` defaults to the last targets minus home."""
        return build_proprio_obs(self.joint_pos_rel, self.joint_vel, self.base_lin_vel_b,
                                 self.base_ang_vel_b, self.projected_gravity_b, self._last_action(last_action))

    def privileged_obs(self) -> np.ndarray:
        """Simulation-only facts (N, 64): material, armature, link masses, pelvis wrench (base frame)."""
        p = self.params
        return build_privileged_obs(p.static_friction, p.dynamic_friction, p.restitution, p.armature,
                                    p.link_mass_kg, to_base_frame(self.rot_wb, self.base_force_w),
                                    to_base_frame(self.rot_wb, self.base_torque_w))

    def teacher_state(self, last_action: np.ndarray | None = None) -> np.ndarray:
        """Teacher robot state s_t (N, 175), privileged block included."""
        return build_teacher_state(self.base_lin_vel_b, self.base_ang_vel_b, self.projected_gravity_b,
                                   self.keypoint_pos_b, self.joint_pos_rel, self.joint_vel,
                                   self._last_action(last_action), self.privileged_obs())
