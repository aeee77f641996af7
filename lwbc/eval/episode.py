"""One batch of evaluation episodes as it is recorded and judged, step by step.

:class:`EpisodeBuffer` keeps, for every world of a batch, what each control step left behind (the
robot's keypoints, pelvis pose, joints and foot sensors, the reference of that instant) and
applies the success rule of :mod:`lwbc.eval.metrics` to that step, from the simulator state and
the reference alone: the training task's own terminations play no part (they are switched off in
evaluation, see :func:`lwbc.eval.runner.make_eval_task_cfg`). :func:`episode_metrics` turns one
world's recorded arrays into the suite's metrics.

Root-relative keypoint errors use the pelvis of the keypoint sensors' instant (one physics step
before the returned state, ``BatchedSim.sensor_base_pos_w``), so root and keypoints are one pose;
the rule's fall test and the heading use the pelvis pose after the step, as the task's did.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from lwbc.eval import metrics

if TYPE_CHECKING:
    from lwbc.tasks.tracking import TrackingTask


@dataclass(frozen=True)
class Failure:
    """How an episode ended: ``reason`` '' (it succeeded) or one of :data:`~lwbc.eval.metrics.FAILURE_REASONS`."""

    reason: str = ""
    time_s: float = math.nan
    """Time of the breach since the episode started (end of that control step); NaN when it succeeded."""

    def __bool__(self) -> bool:
        """True when the episode failed (so ``if failure:`` reads as ``if terminated:`` did)."""
        return bool(self.reason)


class EpisodeBuffer:
    """Per-world trajectories of a batch (world axis first, then control steps) and the rule's verdicts."""

    KEYS = ("keypoint", "keypoint_ref", "q", "q_ref", "root", "root_ref", "quat", "quat_ref", "foot_vel", "foot_force")

    def __init__(self, num_worlds: int, horizon: int, num_keypoints: int, num_joints: int, num_feet: int,
                 with_reference: bool) -> None:
        n, h = num_worlds, horizon
        shapes = {"keypoint": (num_keypoints, 3), "keypoint_ref": (num_keypoints, 3), "q": (num_joints,),
                  "q_ref": (num_joints,), "root": (3,), "root_ref": (3,), "quat": (4,), "quat_ref": (4,),
                  "foot_vel": (num_feet, 3), "foot_force": (num_feet,)}
        self.arrays = {key: np.zeros((n, h, *shape)) for key, shape in shapes.items()}
        self.with_reference = with_reference
        """False for text-command episodes: their clip is only a start pose, so only falls count."""

    def record(self, t: int, task: TrackingTask, sim_failed: np.ndarray) -> np.ndarray:
        """Store step ``t`` of every world of ``task`` (just stepped); return (N,) failure reasons ('' = none)."""
        sim = task.sim
        ref = task.ref.frame(task.clip, task.time_s)
        offset = task.ref_offset_w
        values = {"keypoint": sim.keypoint_pos_w, "keypoint_ref": ref.keypoint_pos_w + offset[:, None, :],
                  "q": sim.joint_pos, "q_ref": ref.joint_pos, "root": sim.sensor_base_pos_w,
                  "root_ref": ref.root_pos_w + offset, "quat": sim.base_quat_w, "quat_ref": ref.root_quat_wxyz,
                  "foot_vel": sim.foot_lin_vel_w, "foot_force": sim.foot_contact_force}
        for key, value in values.items():
            self.arrays[key][:, t] = value
        return metrics.judge_step(metrics.is_fallen(sim.base_pos_w, sim.base_quat_w),
                                  metrics.mean_keypoint_distance_m(values["keypoint"], values["keypoint_ref"]),
                                  metrics.yaw_error_deg(values["quat"], values["quat_ref"]), sim_failed,
                                  self.with_reference)

    def episode(self, world: int, steps: int) -> dict[str, np.ndarray]:
        """The first ``steps`` recorded steps of one world."""
        return {key: value[world, :steps] for key, value in self.arrays.items()}


def episode_metrics(names: tuple[str, ...], rec: dict[str, np.ndarray], failed: bool, steps: int,
                    dt_s: float, push_count: int = 0, planned_steps: int | None = None) -> dict[str, float]:
    """The suite's metrics of one recorded episode (arrays with a leading time axis, keys of :class:`EpisodeBuffer`);
    ``planned_steps`` is the episode's planned length (``steps`` when not given)."""
    keypoint, keypoint_ref, root, root_ref = rec["keypoint"], rec["keypoint_ref"], rec["root"], rec["root_ref"]
    robot_contacts = metrics.compute_robot_contacts(rec["foot_force"])

    @functools.cache
    def quality_terms() -> tuple[float, float]:
        return metrics.compute_motion_quality_terms(keypoint, keypoint_ref, rec["q"], rec["q_ref"])

    def quality() -> float:
        keypoint_term, joint_term = quality_terms()
        return metrics.QUALITY_KEYPOINT_WEIGHT * keypoint_term + (1.0 - metrics.QUALITY_KEYPOINT_WEIGHT) * joint_term

    def ref_contacts() -> np.ndarray:
        return metrics.compute_reference_contacts(keypoint_ref[:, list(metrics.FOOT_KEYPOINTS)], dt_s)

    funcs: dict[str, Callable[[], float]] = {
        "success": lambda: metrics.compute_success(failed),
        "stability": lambda: metrics.compute_stability(failed, steps),
        "motion_quality": quality,
        "motion_quality_clip": lambda: metrics.compute_motion_quality_over_clip(quality(), steps,
                                                                                planned_steps or steps),
        "motion_quality_keypoint": lambda: quality_terms()[0],
        "motion_quality_joint": lambda: quality_terms()[1],
        "keypoint_error_mm": lambda: metrics.compute_keypoint_error_mm(keypoint, keypoint_ref),
        "keypoint_error_max_mm": lambda: metrics.compute_keypoint_error_mm(keypoint, keypoint_ref, reduce="max"),
        "root_keypoint_error_mm": lambda: metrics.compute_root_relative_keypoint_error_mm(keypoint, keypoint_ref,
                                                                                          root, root_ref),
        "local_keypoint_error_mm": lambda: metrics.compute_local_keypoint_error_mm(keypoint, keypoint_ref, root,
                                                                                   root_ref, rec["quat"],
                                                                                   rec["quat_ref"]),
        "hand_error_mm": lambda: metrics.compute_keypoint_error_mm(keypoint, keypoint_ref, metrics.HAND_KEYPOINTS),
        "foot_error_mm": lambda: metrics.compute_keypoint_error_mm(keypoint, keypoint_ref, metrics.FOOT_KEYPOINTS),
        "root_pos_error_m": lambda: metrics.compute_root_position_error_m(root, root_ref),
        "root_pos_error_max_m": lambda: metrics.compute_root_position_error_m(root, root_ref, reduce="max"),
        "root_yaw_error_deg": lambda: metrics.compute_root_yaw_error_deg(rec["quat"], rec["quat_ref"]),
        "root_yaw_error_max_deg": lambda: metrics.compute_root_yaw_error_deg(rec["quat"], rec["quat_ref"],
                                                                             reduce="max"),
        "root_velocity_error_m_per_s": lambda: metrics.compute_root_velocity_error(root, root_ref, dt_s),
        "travel_ratio": lambda: metrics.compute_travel_ratio(root, root_ref),
        "final_yaw_error_deg": lambda: metrics.compute_final_yaw_error_deg(rec["quat"], rec["quat_ref"]),
        "joint_error_rad": lambda: metrics.compute_joint_error_rad(rec["q"], rec["q_ref"]),
        "leg_joint_error_rad": lambda: metrics.compute_joint_group_error_rad(rec["q"], rec["q_ref"], "leg"),
        "arm_joint_error_rad": lambda: metrics.compute_joint_group_error_rad(rec["q"], rec["q_ref"], "arm"),
        "wrist_joint_error_rad": lambda: metrics.compute_joint_group_error_rad(rec["q"], rec["q_ref"], "wrist"),
        "velocity_error_m_per_s": lambda: metrics.compute_velocity_error(keypoint, keypoint_ref, dt_s),
        "acceleration_error_m_per_s2": lambda: metrics.compute_acceleration_error(keypoint, keypoint_ref, dt_s),
        "jerk_m_per_s3": lambda: metrics.compute_jerk(keypoint, dt_s),
        "foot_sliding_m_per_s": lambda: metrics.compute_foot_sliding(rec["foot_vel"], rec["foot_force"]),
        "single_support_share": lambda: metrics.compute_single_support_share(robot_contacts),
        "ref_single_support_share": lambda: metrics.compute_single_support_share(ref_contacts()),
        "touchdowns_per_s": lambda: metrics.compute_touchdowns_per_s(robot_contacts, dt_s),
        "ref_touchdowns_per_s": lambda: metrics.compute_touchdowns_per_s(ref_contacts(), dt_s),
        "contact_agreement": lambda: metrics.compute_contact_agreement(robot_contacts, ref_contacts()),
        "push_count": lambda: float(push_count),
    }
    return {name: funcs[name]() for name in names}


EPISODE_METRICS: tuple[str, ...] = (
    "success", "stability", "motion_quality", "motion_quality_clip", "motion_quality_keypoint", "motion_quality_joint",
    "keypoint_error_mm", "keypoint_error_max_mm", "root_keypoint_error_mm",
    "local_keypoint_error_mm", "hand_error_mm", "foot_error_mm", "root_pos_error_m", "root_pos_error_max_m",
    "root_yaw_error_deg", "root_yaw_error_max_deg", "root_velocity_error_m_per_s", "travel_ratio",
    "final_yaw_error_deg", "joint_error_rad", "leg_joint_error_rad", "arm_joint_error_rad", "wrist_joint_error_rad",
    "velocity_error_m_per_s", "acceleration_error_m_per_s2", "jerk_m_per_s3", "foot_sliding_m_per_s",
    "single_support_share", "ref_single_support_share", "touchdowns_per_s", "ref_touchdowns_per_s",
    "contact_agreement", "push_count",
)
"""Every metric :func:`episode_metrics` computes, in table order (the suite schema accepts exactly these)."""

__all__ = ["Failure", "EpisodeBuffer", "episode_metrics", "EPISODE_METRICS"]
