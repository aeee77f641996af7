"""Reward and termination terms of the tracking task, as named functions in tables.

A preset is data: a table of reward terms (weight, kernel, whether it is a regulariser) and a
table of termination terms, each a small function of :class:`StepInputs` (the state after a
control step and the reference of that instant). ``paper`` is the paper's 15-term table with
its terminations; ``tracker`` tracks an anchor body, anchor-relative keypoints, joints,
velocities and the feet (:mod:`lwbc.tasks.tracker_rewards`) and terminates on per-body height,
orientation relative to the reference, heading and anchor drift. The task sums
``weight * term`` (regularisers scaled by the phase-in factor), logs every term's mean, and ends
an episode when any termination term is true.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np

from lwbc.errors import LwbcError, choices_message
from lwbc.math import quat_to_rotmat, yaw_of_rotmat
from lwbc.tasks import rewards, tracker_rewards

FOOT_KEYPOINTS = slice(5, 7)
"""Left and right foot in the keypoint order (torso, elbows, hands, feet)."""
HAND_KEYPOINTS = slice(3, 5)
CONTACT_FORCE_N = 20.0
"""A foot is in contact when its sole carries more than this (the reference's contact comes from its heights)."""


class StepInputs:
    """Everything a term may read after one control step; derived quantities computed once, on demand."""

    def __init__(self, task: object, sim: object, ref: object, ref_offset_w: np.ndarray, ref_contact: np.ndarray,
                 ref_foot_vel_w: np.ndarray, residual: np.ndarray, last_residual: np.ndarray,
                 applied: np.ndarray, last_applied: np.ndarray, stance_time_s: np.ndarray,
                 failed: np.ndarray) -> None:
        self.task, self.sim, self.ref = task, sim, ref
        self.ref_offset_w = ref_offset_w
        self.ref_contact = ref_contact
        """(N, 2) bool: the reference's feet on the floor."""
        self.ref_foot_vel_w = ref_foot_vel_w
        self.residual, self.last_residual = residual, last_residual
        """(N, 27) residual actions in raw units (target - reference) / scale, this and last step."""
        self.applied, self.last_applied = applied, last_applied
        """(N, 27) PD targets minus home, this and last step (the paper's action-rate input)."""
        self.stance_time_s = stance_time_s
        self.failed = failed
        self.terminated = np.zeros(len(failed), dtype=bool)
        """Filled in by the task after the termination table ran (the termination reward reads it)."""

    @cached_property
    def ref_keypoint_pos_w(self) -> np.ndarray:
        """(N, 7, 3) reference keypoints, shifted by the relative-tracking offset."""
        return self.ref.keypoint_pos_w + self.ref_offset_w[:, None, :]

    @cached_property
    def ref_root_pos_w(self) -> np.ndarray:
        """(N, 3) reference pelvis position, shifted by the offset."""
        return self.ref.root_pos_w + self.ref_offset_w

    @cached_property
    def ref_rot_wb(self) -> np.ndarray:
        """(N, 3, 3) reference pelvis orientation."""
        return quat_to_rotmat(self.ref.root_quat_wxyz)

    @cached_property
    def ref_projected_gravity_b(self) -> np.ndarray:
        """(N, 3) gravity in the reference pelvis frame."""
        return -self.ref_rot_wb[:, 2, :]

    @cached_property
    def body_rel(self) -> np.ndarray:
        """(N, 7, 3) robot keypoints relative to its pelvis, heading-aligned."""
        return tracker_rewards.heading_frame_positions(self.sim.keypoint_pos_w, self.sim.sensor_base_pos_w, self.sim.rot_wb)

    @cached_property
    def ref_body_rel(self) -> np.ndarray:
        """(N, 7, 3) reference keypoints relative to the reference pelvis, heading-aligned."""
        return tracker_rewards.heading_frame_positions(self.ref_keypoint_pos_w, self.ref_root_pos_w, self.ref_rot_wb)

    @cached_property
    def contact(self) -> np.ndarray:
        """(N, 2) bool: the robot's feet in contact."""
        return self.sim.foot_contact_force > CONTACT_FORCE_N

    @cached_property
    def keypoint_height_err_m(self) -> np.ndarray:
        """(N, 7) absolute height error of each keypoint."""
        return np.abs(self.sim.keypoint_pos_w[..., 2] - self.ref_keypoint_pos_w[..., 2])

    @cached_property
    def heading_err_rad(self) -> np.ndarray:
        """(N,) absolute heading difference to the reference pelvis, in [0, pi]."""
        d = yaw_of_rotmat(self.sim.rot_wb) - yaw_of_rotmat(self.ref_rot_wb)
        return np.abs(np.arctan2(np.sin(d), np.cos(d)))


@dataclass(frozen=True)
class RewardTerm:
    """One weighted reward term."""

    weight: float
    func: Callable[[StepInputs], np.ndarray]
    regulariser: bool = False
    """Penalties on effort and smoothness, phased in over training (``TaskCfg.penalty_ramp_env_steps``)."""


def _sim(name: str) -> Callable[[StepInputs], np.ndarray]:
    return lambda s: getattr(s.sim, name)


PAPER_REWARDS: dict[str, RewardTerm] = {
    "lin_vel_z": RewardTerm(-0.2, lambda s: rewards.compute_lin_vel_z(s.sim.base_lin_vel_b)),
    "ang_vel_xy": RewardTerm(-0.05, lambda s: rewards.compute_ang_vel_xy(s.sim.base_ang_vel_b)),
    "joint_torque": RewardTerm(-2e-6, lambda s: rewards.compute_joint_torque(s.sim.actuator_torque)),
    "joint_acc": RewardTerm(-1e-7, lambda s: rewards.compute_joint_acc(s.sim.joint_acc)),
    "action_rate": RewardTerm(-0.05, lambda s: rewards.compute_action_rate(s.applied, s.last_applied)),
    "energy": RewardTerm(-1e-6, lambda s: rewards.compute_energy(s.sim.actuator_torque, s.sim.joint_vel)),
    "termination": RewardTerm(-200.0, lambda s: rewards.compute_termination(s.terminated)),
    "joint_limit": RewardTerm(-1.0, lambda s: rewards.compute_joint_limit(s.sim.joint_pos, s.task.joint_lo, s.task.joint_hi)),
    "orientation": RewardTerm(-10.0, lambda s: rewards.compute_orientation(s.sim.projected_gravity_b)),
    "feet_slide": RewardTerm(-0.1, lambda s: rewards.compute_feet_slide(s.sim.foot_contact_force, s.sim.foot_lin_vel_w)),
    "hip_deviation": RewardTerm(-0.03, lambda s: rewards.compute_joint_deviation(s.sim.joint_pos, s.task.home,
                                                                           s.task.hip_index)),
    "leg_deviation": RewardTerm(-0.01, lambda s: rewards.compute_joint_deviation(s.sim.joint_pos, s.task.home,
                                                                           s.task.leg_index)),
    "keypoint_tracking": RewardTerm(1.0, lambda s: rewards.compute_keypoint_tracking(s.sim.keypoint_pos_w,
                                                                                    s.ref_keypoint_pos_w)),
    "joint_tracking": RewardTerm(1.0, lambda s: rewards.compute_joint_tracking(s.sim.joint_pos, s.ref.joint_pos)),
    "single_stance": RewardTerm(1.5, lambda s: rewards.compute_single_stance(s.stance_time_s, s.ref.keypoint_pos_w[:, 5:7, 2])),
}
"""The paper's table (weights as published); no term is phased in."""
assert tuple(PAPER_REWARDS) == tuple(rewards.REWARD_WEIGHTS) and all(
    PAPER_REWARDS[k].weight == w for k, w in rewards.REWARD_WEIGHTS.items())

TRACKER_REWARDS: dict[str, RewardTerm] = {
    # Both anchor terms 1.0, not 0.5 (reports/teacher/ab.md, at equal CPU, two seeds each): with
    # the drift termination at 0.35 m, anchor_pos 1.0 took success from 56.5 / 46.3 % to
    # 68.1 / 68.1 % (iteration 6,000 on); anchor_ori 1.0 then from 61.6 / 65.3 % to 79.6 / 73.1 %
    # (iteration 6,600 on): the teacher returns to its reference's place and heading after pushes.
    "anchor_pos": RewardTerm(1.0, lambda s: tracker_rewards.compute_anchor_pos(s.sim.sensor_base_pos_w, s.ref_root_pos_w)),
    "anchor_ori": RewardTerm(1.0, lambda s: tracker_rewards.compute_anchor_ori(s.sim.rot_wb, s.ref_rot_wb)),
    "body_pos": RewardTerm(1.0, lambda s: tracker_rewards.compute_body_pos(s.body_rel, s.ref_body_rel)),
    # joint_pos 3.0, not 1.0 (reports/teacher/ab.md, from iteration 8,200 at learning rate 1e-4, two
    # seeds): paper motion quality +0.045 [0.041, 0.049] and +0.009 [0.005, 0.013], success +1.9 and
    # +1.4 points (not resolved).
    "joint_pos": RewardTerm(3.0, lambda s: tracker_rewards.compute_joint_pos(s.sim.joint_pos, s.ref.joint_pos)),
    "root_lin_vel": RewardTerm(1.0, lambda s: tracker_rewards.compute_root_lin_vel(s.sim.base_lin_vel_w, s.ref.root_lin_vel_w)),
    "root_ang_vel": RewardTerm(1.0, lambda s: tracker_rewards.compute_root_ang_vel(s.sim.base_ang_vel_w, s.ref.root_ang_vel_w)),
    "foot_pos": RewardTerm(0.5, lambda s: tracker_rewards.compute_foot_pos(s.body_rel[:, FOOT_KEYPOINTS],
                                                             s.ref_body_rel[:, FOOT_KEYPOINTS])),
    "foot_vel": RewardTerm(0.5, lambda s: tracker_rewards.compute_foot_vel(s.sim.foot_lin_vel_w, s.ref_foot_vel_w)),
    "contact_match": RewardTerm(0.5, lambda s: tracker_rewards.compute_contact_match(s.contact, s.ref_contact)),
    "feet_slide": RewardTerm(-0.5, lambda s: tracker_rewards.compute_loaded_foot_speed(s.sim.foot_contact_force,
                                                                         s.sim.foot_lin_vel_w, rewards.FOOT_CONTACT_FORCE_N)),
    "action_rate": RewardTerm(-0.1, lambda s: tracker_rewards.compute_residual_rate(s.residual, s.last_residual), True),
    "joint_limit": RewardTerm(-10.0, lambda s: tracker_rewards.compute_soft_joint_limit(s.sim.joint_pos, s.task.joint_lo,
                                                                          s.task.joint_hi)),
    "relative_tilt": RewardTerm(-1.0, lambda s: tracker_rewards.compute_relative_tilt(s.sim.projected_gravity_b,
                                                                        s.ref_projected_gravity_b)),
    "joint_torque": RewardTerm(-2e-7, lambda s: rewards.compute_joint_torque(s.sim.actuator_torque), True),
    "joint_acc": RewardTerm(-1e-8, lambda s: rewards.compute_joint_acc(s.sim.joint_acc), True),
    "termination": RewardTerm(-50.0, lambda s: rewards.compute_termination(s.terminated)),
    # -1e-3, not 0 (reports/teacher/ab.md, from iteration 9,000, two seeds): paper motion quality
    # +0.051 [0.047, 0.056] and +0.013 [0.008, 0.018], success +0.5 and +0.0 points (not resolved).
    "residual_magnitude": RewardTerm(-1e-3, lambda s: tracker_rewards.compute_residual_magnitude(s.residual)),
}
"""Anchor, body, joint, velocity and foot tracking; penalties relative to the reference; the
effort and smoothness penalties (torques and accelerations 10x below the paper's) phase in."""

ADDED_REWARD_TERMS: dict[str, dict[str, float]] = {"tracker": {"residual_magnitude": 0.0}}
"""Terms added to a preset after training states were written, with the weight that reproduces the
old behaviour: a stored configuration without them is upgraded with these (new terms go last)."""

REWARD_PRESETS: dict[str, dict[str, RewardTerm]] = {"paper": PAPER_REWARDS, "tracker": TRACKER_REWARDS}


Termination = Callable[[StepInputs, Any], np.ndarray]
"""A termination term: (inputs, thresholds) -> (N,) bool; the thresholds are ``TaskCfg``'s fields."""


def _paper_lost(s: StepInputs, lim: Any) -> np.ndarray:
    keypoint_err = np.linalg.norm(s.sim.keypoint_pos_w - s.ref_keypoint_pos_w, axis=-1).mean(axis=1)
    too_high = s.keypoint_height_err_m.max(axis=1) > lim.max_keypoint_height_err_m
    return too_high | (keypoint_err > lim.max_keypoint_err_m)


PAPER_TERMINATIONS: dict[str, Termination] = {
    "fall": lambda s, lim: s.sim.base_pos_w[:, 2] < lim.fall_height_m,
    "tilt": lambda s, lim: s.sim.projected_gravity_b[:, 2] > lim.max_tilt_gravity_z,
    "tracking_lost": _paper_lost,
    "sim_failure": lambda s, lim: np.asarray(s.failed, bool),
}

TRACKER_TERMINATIONS: dict[str, Termination] = {
    "anchor_height": lambda s, lim: np.abs(s.sim.sensor_base_pos_w[:, 2] - s.ref_root_pos_w[:, 2])
    > lim.max_anchor_height_err_m,
    "foot_height": lambda s, lim: s.keypoint_height_err_m[:, FOOT_KEYPOINTS].max(axis=1) > lim.max_foot_height_err_m,
    "hand_height": lambda s, lim: s.keypoint_height_err_m[:, HAND_KEYPOINTS].max(axis=1) > lim.max_hand_height_err_m,
    "orientation": lambda s, lim: np.linalg.norm(s.sim.projected_gravity_b - s.ref_projected_gravity_b, axis=1)
    > lim.max_gravity_err,
    "heading": lambda s, lim: s.heading_err_rad > lim.max_heading_err_rad,
    "drift": lambda s, lim: np.linalg.norm(s.sim.sensor_base_pos_w[:, :2] - s.ref_root_pos_w[:, :2], axis=1)
    > lim.max_anchor_drift_m,
    "sim_failure": lambda s, lim: np.asarray(s.failed, bool),
}

TERMINATION_PRESETS: dict[str, dict[str, Termination]] = {"paper": PAPER_TERMINATIONS,
                                                           "tracker": TRACKER_TERMINATIONS}
PRESETS: tuple[str, ...] = tuple(REWARD_PRESETS)


def reward_table(preset: str) -> dict[str, RewardTerm]:
    """The reward terms of a preset (error lists the presets)."""
    if preset not in REWARD_PRESETS:
        raise LwbcError(choices_message("reward preset", preset, PRESETS))
    return REWARD_PRESETS[preset]


def termination_table(preset: str) -> dict[str, Termination]:
    """The termination terms of a preset."""
    if preset not in TERMINATION_PRESETS:
        raise LwbcError(choices_message("termination preset", preset, PRESETS))
    return TERMINATION_PRESETS[preset]
