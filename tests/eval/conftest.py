"""Tiny motion libraries and policies for the evaluation tests (no trained checkpoint needed)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from lwbc.motion.library import MotionClip, MotionLibrary
from lwbc.robot.g1 import build_g1_model, make_g1_cfg
from lwbc.robot.joints import JOINT_NAMES_27, KEYPOINT_NAMES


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
    kp = np.zeros((len(t), len(KEYPOINT_NAMES), 3))
    for i, q in enumerate(qpos):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        kp[i] = [data.site(f"kp_{n}").xpos for n in KEYPOINT_NAMES]
    root, joint = qpos[:, :3].copy(), qpos[:, 7:].copy()
    return MotionClip(name=name, captions=(name.replace("_", " "),), difficulty=difficulty, fps=fps,
                      root_pos_w=root, root_quat_wxyz=qpos[:, 3:7].copy(),
                      root_lin_vel_w=np.gradient(root, 1 / fps, axis=0), root_ang_vel_w=np.zeros_like(root),
                      joint_pos=joint, joint_vel=np.gradient(joint, 1 / fps, axis=0), keypoints_pos_w=kp,
                      keypoints_pos_b=kp - root[:, None, :])


@pytest.fixture(scope="session")
def eval_clips() -> list[MotionClip]:
    """An easy and a hard 1.2 s clip, with captions."""
    return [make_clip("stand_wave", "easy", 1.2, 0.5, 0.0), make_clip("sway", "hard", 1.2, 0.0, 0.02)]


@pytest.fixture(scope="session")
def library_path(tmp_path_factory: pytest.TempPathFactory, eval_clips: list[MotionClip]) -> Path:
    """The tiny clips written as a motion library file."""
    lib = MotionLibrary(num_dof=27, joint_names=tuple(JOINT_NAMES_27), keypoint_names=tuple(KEYPOINT_NAMES),
                        fps=50.0, clips=tuple(eval_clips))
    return lib.save(tmp_path_factory.mktemp("motions") / "tiny.npz")


@pytest.fixture(scope="session")
def teacher_ckpt(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A randomly initialised teacher saved as a checkpoint (small output layer: near the reference)."""
    import torch

    from lwbc.policies.checkpoint import make_contract, make_meta, save_checkpoint
    from lwbc.policies.teacher import TeacherActor, make_teacher_cfg

    torch.manual_seed(0)
    module = TeacherActor(make_teacher_cfg(hidden=(32, 32)))
    with torch.no_grad():
        module.mlp[-1].weight.mul_(0.01)
        module.mlp[-1].bias.zero_()
    meta = make_meta("teacher", module.cfg.to_dict(), make_contract(),
                     train_config={"action_parameterisation": "reference_residual"})
    return save_checkpoint(tmp_path_factory.mktemp("ckpt") / "teacher.pt", module, meta)


@pytest.fixture(scope="session")
def student_ckpt(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A random compact CVAE student with the 64-d hashing text encoder."""
    import torch

    from lwbc.policies.checkpoint import make_contract, make_meta, save_checkpoint
    from lwbc.policies.students import make_student, make_student_cfg

    torch.manual_seed(0)
    module = make_student(make_student_cfg("cvae", "compact", text_dim=64))
    meta = make_meta("cvae", module.cfg.to_dict(), make_contract(), text_encoder={"id": "hashing:64", "dim": 64})
    return save_checkpoint(tmp_path_factory.mktemp("ckpt") / "cvae.pt", module, meta)
