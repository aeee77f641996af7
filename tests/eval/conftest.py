"""Tiny motion libraries and policies for the evaluation tests (no trained checkpoint needed)."""

from __future__ import annotations

from pathlib import Path

import pytest

from clipfactory import make_clip

from lwbc.motion.library import MotionClip, MotionLibrary
from lwbc.robot.joints import JOINT_NAMES_27, KEYPOINT_NAMES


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
    meta = make_meta("teacher", module.cfg.to_dict(), make_contract(action_offset="reference_joint_pos"),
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
