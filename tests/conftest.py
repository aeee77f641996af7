"""Shared fixtures: small reference clips made from the G1's own kinematics (no motion library needed)."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
import pytest

from lwbc.robot.g1 import build_g1_model, make_g1_cfg
from lwbc.robot.joints import KEYPOINT_NAMES


@dataclass
class SimpleClip:
    name: str
    difficulty: str
    fps: float
    root_pos_w: np.ndarray
    root_quat_wxyz: np.ndarray
    joint_pos: np.ndarray
    joint_vel: np.ndarray
    keypoints_pos_w: np.ndarray


def make_clip(name: str, difficulty: str, seconds: float, arm_wave_rad: float, sway_m: float) -> SimpleClip:
    """A G1 clip: home pose with a sinusoidal arm motion and a small pelvis sway, keypoints by FK."""
    model = build_g1_model(make_g1_cfg(27))
    data = mujoco.MjData(model)
    fps = 50.0
    t = np.arange(int(seconds * fps)) / fps
    home = model.key("home").qpos.copy()
    qpos = np.tile(home, (len(t), 1))
    qpos[:, 1] += sway_m * np.sin(2 * np.pi * 0.5 * t)
    shoulder = 7 + 13  # left_shoulder_pitch in the 27-DoF order
    qpos[:, shoulder] += arm_wave_rad * np.sin(2 * np.pi * 0.5 * t)
    kp = np.zeros((len(t), len(KEYPOINT_NAMES), 3))
    for i, q in enumerate(qpos):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        kp[i] = [data.site(f"kp_{n}").xpos for n in KEYPOINT_NAMES]
    joint = qpos[:, 7:]
    return SimpleClip(name, difficulty, fps, qpos[:, :3].copy(), qpos[:, 3:7].copy(), joint,
                      np.gradient(joint, 1 / fps, axis=0), kp)


@pytest.fixture(scope="session")
def tiny_clips() -> list[SimpleClip]:
    return [make_clip("stand_wave", "easy", 3.0, 0.5, 0.0), make_clip("sway", "hard", 3.0, 0.0, 0.02)]
