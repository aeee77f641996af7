"""Slow learning checks (``python -m pytest -m slow``): minutes, not seconds."""

from __future__ import annotations

import numpy as np
import pytest

from lwbc.text.encoders import make_text_encoder
from lwbc.train.student import StudentTrainer, make_student_train_cfg
from lwbc.train.teacher import TeacherTrainer, make_teacher_train_cfg


@pytest.mark.slow
@pytest.mark.parametrize("arch", ["cvae", "mlp"])
def test_dagger_student_learns_to_imitate_the_teacher(arch, tiny_clips, tmp_path) -> None:
    """Over 30 DAgger iterations the student's action error against the teacher's labels falls by half."""
    teacher = TeacherTrainer(make_teacher_train_cfg(num_envs=4, seed=0, num_steps_per_env=8, save_interval=100,
                                                    num_mini_batches=1, num_learning_epochs=1),
                             tiny_clips, tmp_path / "teacher", "tiny")
    teacher.train(1, progress=False)
    teacher_path = teacher.export_policy(tmp_path / "teacher.pt")
    teacher.close()
    cfg = make_student_train_cfg(arch, "compact", num_envs=16, seed=0, steps_per_iteration=24,
                                 buffer_capacity=4096, batch_size=256, save_interval=1000, torch_threads=1)
    student = StudentTrainer(cfg, tiny_clips, str(teacher_path), make_text_encoder("hashing"), tmp_path / "s", "tiny")
    history = student.train(30, progress=False)
    student.close()
    err = np.array([row["action_mse"] for row in history])
    assert err[-5:].mean() < 0.5 * err[:3].mean()
