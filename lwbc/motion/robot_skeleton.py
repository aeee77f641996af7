"""The G1 as retargeting measures it: the rigid offsets that root the scaled human limbs (hips in
the pelvis frame, shoulders in the torso frame, the foot keypoint and the sole under the ankle)
and the segment lengths the human's are scaled to (:mod:`lwbc.motion.scaling`), read off a
compiled G1 model at the zero pose by :func:`measure_robot_skeleton`.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

SIDES: tuple[str, ...] = ("left", "right")


@dataclass(frozen=True)
class RobotSkeleton:
    """The G1's rigid offsets and segment lengths, measured on the model at the zero pose."""

    hip_b: np.ndarray
    """(2, 3) left and right hip centres (hip roll link origins) in the pelvis frame."""
    torso_b: np.ndarray
    """(3,) torso link origin (the torso keypoint) in the pelvis frame."""
    shoulder_t: np.ndarray
    """(2, 3) shoulder centres (shoulder roll link origins) in the torso frame."""
    sole_f: np.ndarray
    """(2, 3) foot keypoint relative to the ankle pitch link origin, in the foot frame."""
    sole_points_f: np.ndarray
    """(2, K, 3) lowest points of the sole capsules (ends, radius below) relative to the ankle
    pitch link origin, in the foot frame."""
    thigh_m: float
    shin_m: float
    upper_arm_m: float
    forearm_m: float
    """Elbow to the hand keypoint (on the palm)."""
    ankle_pitch_range: tuple[float, float] = (-0.873, 0.524)
    """Range of the ankle pitch joint (rad; positive points the toe down)."""

    @property
    def leg_m(self) -> float:
        """Thigh plus shin."""
        return self.thigh_m + self.shin_m


def measure_robot_skeleton(model: mujoco.MjModel) -> RobotSkeleton:
    """Measure the offsets and segment lengths of a G1 model at the zero pose (base at the origin)."""
    data = mujoco.MjData(model)
    data.qpos[:] = 0.0
    data.qpos[3] = 1.0
    mujoco.mj_kinematics(model, data)

    def pos(body: str) -> np.ndarray:
        return data.xpos[model.body(body).id].copy()

    def frame(body: str) -> np.ndarray:
        return data.xmat[model.body(body).id].reshape(3, 3).copy()

    # The torso link is fused into the waist yaw link in the 27-DoF model; its keypoint site
    # (at the torso origin, axes aligned) stands for it in both variants.
    torso_site = model.site("kp_torso").id
    pelvis, torso = pos("pelvis"), data.site_xpos[torso_site].copy()
    r_torso = data.site_xmat[torso_site].reshape(3, 3).copy()
    hips = np.stack([pos(f"{s}_hip_roll_link") - pelvis for s in SIDES])
    shoulders = np.stack([r_torso.T @ (pos(f"{s}_shoulder_roll_link") - torso) for s in SIDES])
    soles = np.stack([
        frame(f"{s}_ankle_roll_link").T
        @ (data.site_xpos[model.site(f"kp_{s}_foot").id] - pos(f"{s}_ankle_pitch_link"))
        for s in SIDES
    ])

    points = []
    for s in SIDES:
        foot = model.body(f"{s}_ankle_roll_link").id
        r_foot, ankle = frame(f"{s}_ankle_roll_link"), pos(f"{s}_ankle_pitch_link")
        ends = []
        for g in np.nonzero((model.geom_bodyid == foot) & (model.geom_type == mujoco.mjtGeom.mjGEOM_CAPSULE))[0]:
            axis = data.geom_xmat[g].reshape(3, 3)[:, 2] * model.geom_size[g, 1]
            for end in (data.geom_xpos[g] + axis, data.geom_xpos[g] - axis):
                ends.append(r_foot.T @ (end - ankle) - np.array([0.0, 0.0, model.geom_size[g, 0]]))
        points.append(np.array(ends))

    def seg(a: str, b: str) -> float:
        return float(np.mean([np.linalg.norm(pos(b.format(s)) - pos(a.format(s))) for s in SIDES]))

    hand = np.mean([np.linalg.norm(data.site_xpos[model.site(f"kp_{s}_hand").id] - pos(f"{s}_elbow_link"))
                    for s in SIDES])
    return RobotSkeleton(
        hip_b=hips, torso_b=torso - pelvis, shoulder_t=shoulders, sole_f=soles, sole_points_f=np.stack(points),
        thigh_m=seg("{}_hip_roll_link", "{}_knee_link"),
        shin_m=seg("{}_knee_link", "{}_ankle_pitch_link"),
        upper_arm_m=seg("{}_shoulder_roll_link", "{}_elbow_link"),
        forearm_m=float(hand),
        ankle_pitch_range=tuple(float(v) for v in model.jnt_range[model.joint("left_ankle_pitch_joint").id]),
    )
