"""Small G1 reference clips made from the robot's own kinematics (no motion library needed).

Shared by the test folders (``tests`` is on pytest's ``pythonpath``)."""

from __future__ import annotations

import numpy as np

from lwbc.motion.library import MotionClip
from lwbc.robot.g1 import build_g1_model, make_g1_cfg
from lwbc.robot.joints import KEYPOINT_NAMES


def make_clip(name: str, difficulty: str, seconds: float, arm_wave_rad: float, sway_m: float,
              walk_m_per_s: float = 0.0) -> MotionClip:
    """A G1 clip: home pose, sinusoidal left-arm motion, pelvis sway and forward drift; keypoints by FK."""
    import mujoco

    model = build_g1_model(make_g1_cfg(27))
    data = mujoco.MjData(model)
    fps = 50.0
    t = np.arange(int(seconds * fps)) / fps
    qpos = np.tile(model.key("home").qpos.copy(), (len(t), 1))
    qpos[:, 0] += walk_m_per_s * t
    qpos[:, 1] += sway_m * np.sin(2 * np.pi * 0.5 * t)
    qpos[:, 7 + 13] += arm_wave_rad * np.sin(2 * np.pi * 0.5 * t)  # left shoulder pitch
    keypoint_pos = np.zeros((len(t), len(KEYPOINT_NAMES), 3))
    for i, q in enumerate(qpos):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        keypoint_pos[i] = [data.site(f"kp_{n}").xpos for n in KEYPOINT_NAMES]
    root, joint = qpos[:, :3].copy(), qpos[:, 7:].copy()
    return MotionClip(name=name, captions=(name.replace("_", " "),), difficulty=difficulty, fps=fps,
                      root_pos_w=root, root_quat_wxyz=qpos[:, 3:7].copy(),
                      root_lin_vel_w=np.gradient(root, 1 / fps, axis=0), root_ang_vel_w=np.zeros_like(root),
                      joint_pos=joint, joint_vel=np.gradient(joint, 1 / fps, axis=0), keypoint_pos_w=keypoint_pos,
                      keypoint_pos_b=keypoint_pos - root[:, None, :])
