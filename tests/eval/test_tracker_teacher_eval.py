"""Evaluation builds the robot and observation a teacher's contract names (tracker-preset teachers)."""

from __future__ import annotations

import numpy as np

from lwbc.eval.drive import make_free_task
from lwbc.eval.policies import load_eval_policy
from lwbc.eval.runner import make_eval_task_cfg
from lwbc.sim.randomization import make_randomization_cfg
from lwbc.tasks.tracking import TrackingTask
from lwbc.train.teacher import TeacherTrainer, make_teacher_train_cfg


def test_a_tracker_teacher_is_evaluated_on_its_gains_and_observation(tiny_clips, tmp_path) -> None:
    """The task of an evaluation batch has 10 Hz legs and the 379-d observation, and the teacher acts
    in it; a test policy keeps the default robot (30 Hz legs)."""
    cfg = make_teacher_train_cfg(num_envs=4, preset="tracker", num_steps_per_env=4, num_mini_batches=1)
    trainer = TeacherTrainer(cfg, tiny_clips, tmp_path / "run", "tiny")
    trainer.train(1, progress=False)
    leg_kp_train = trainer.task.sim._kp.copy()
    path = trainer.export_policy(tmp_path / "teacher.pt")
    trainer.close()
    policy = load_eval_policy(str(path))
    assert policy.task_overrides["observation"] == "tracker"
    rand = make_randomization_cfg(enabled=False)
    task = TrackingTask(make_eval_task_cfg(2, 0, 1, rand, policy.task_overrides), tiny_clips)
    task.reset(np.arange(2), clip=np.zeros(2, dtype=np.int64), time_s=np.zeros(2))
    assert task.observation().shape == (2, 379)
    assert np.allclose(task.sim._kp, leg_kp_train)
    policy.start(task, ["", ""])
    targets = policy.targets(task)
    assert targets.shape == (2, 27) and np.isfinite(targets).all()
    task.close()
    stand = load_eval_policy("test:stand")
    free = make_free_task(tiny_clips, np.zeros(1, dtype=np.int64), 0, rand, 1, policy=stand)
    assert free.cfg.leg_natural_freq_hz == 30.0 and not free.cfg.terminate
    free.close()
