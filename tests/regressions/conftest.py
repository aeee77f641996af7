"""Tiny inputs of the regression tests (no trained model, no CMU data)."""

from __future__ import annotations

from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def shared(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Read-only inputs: two tiny motion libraries (different clips), a 0-byte one, a random CVAE student
    (hashing encoder) and teacher, a checkpoint torch refuses, a tiny tracking suite."""
    import torch
    from clipfactory import make_clip

    from lwbc.motion.library import MotionLibrary
    from lwbc.policies.checkpoint import make_contract, make_meta, save_checkpoint
    from lwbc.policies.students import make_student, make_student_cfg
    from lwbc.policies.teacher import TeacherActor, make_teacher_cfg
    from lwbc.robot.joints import JOINT_NAMES_27, KEYPOINT_NAMES
    from lwbc.text.encoders import make_text_encoder

    root = tmp_path_factory.mktemp("regression-inputs")
    for name, sway in (("tiny.npz", 0.02), ("other.npz", 0.04)):
        clips = (make_clip("walk_forward", "easy", 1.2, 0.5, 0.0), make_clip("sway", "hard", 1.2, 0.0, sway))
        MotionLibrary(num_dof=27, joint_names=tuple(JOINT_NAMES_27), keypoint_names=tuple(KEYPOINT_NAMES),
                      fps=50.0, clips=clips).save(root / name)
    (root / "empty.npz").write_bytes(b"")
    torch.manual_seed(0)
    cfg = make_student_cfg("cvae", "compact", text_dim=32)
    save_checkpoint(root / "student.pt", make_student(cfg),
                    make_meta("cvae", cfg.to_dict(), make_contract(), make_text_encoder("hashing", dim=32)))
    actor = TeacherActor(make_teacher_cfg(hidden=(32, 32)))
    save_checkpoint(root / "teacher.pt", actor, make_meta("teacher", actor.cfg.to_dict(),
                                                          make_contract(action_offset="reference_joint_pos")))
    import datetime

    torch.save({"saved_at": datetime.datetime(2026, 1, 1)}, root / "foreign.pt")  # torch's weights-only load refuses
    (root / "tiny.toml").write_text(
        'format_version = 1\nname = "tiny"\n[episodes]\nlength_s = 0.2\nseeds = 1\n[perturbations]\n'
        'randomization = false\npushes = false\n[metrics]\nnames = ["success", "motion_quality", '
        '"keypoint_error_mm", "joint_error_rad"]\n')
    return root


@pytest.fixture()
def work(tmp_path: Path) -> Path:
    """A folder of the user's own files: a plan, an unrelated text file, a BVH stub, an empty folder."""
    (tmp_path / "plan.txt").write_text("walk forward: 1\n")
    (tmp_path / "notes.txt").write_text("my notes, not an lwbc file\n")
    (tmp_path / "bvh").mkdir()
    (tmp_path / "bvh" / "clip.bvh").write_text("HIERARCHY\nROOT Hips\n")
    (tmp_path / "folder").mkdir()
    return tmp_path
