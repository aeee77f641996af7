"""The tracker preset: observation, mirror map, terminations, adaptive sampling, training and export."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from lwbc.errors import LwbcError
from lwbc.robot.joints import POLAR_SIGN
from lwbc.sim.layout import TRACKER_REFERENCE_LAYOUT, offsets
from lwbc.tasks.mirror import teacher_obs_mirror
from lwbc.tasks.sampling import PhaseSampler
from lwbc.tasks.tracking import TrackingTask, make_task_cfg
from lwbc.train.teacher import TeacherTrainer, cfg_to_json, check_finite, make_teacher_train_cfg, upgrade_config


def test_tracker_observation_has_the_documented_width_and_an_involutive_mirror() -> None:
    """379 dims; mirroring twice is the identity."""
    perm, sign = teacher_obs_mirror("tracker")
    assert len(perm) == 379 and sorted(perm) == list(range(379))
    x = np.random.default_rng(0).normal(size=379)
    assert np.allclose((x[perm] * sign)[perm] * sign, x)


def test_anchor_rotation_mirror_rule_equals_mirroring_the_rotation() -> None:
    """The 6-D block of M R M (M = diag(1, -1, 1)) is the mirror map applied to R's block."""
    from scipy.spatial.transform import Rotation

    perm, sign = teacher_obs_mirror("tracker")
    block = offsets(TRACKER_REFERENCE_LAYOUT)["anchor_rot6d_b"]
    start = 175 + block.start
    sub_perm, sub_sign = perm[start:start + 6] - start, sign[start:start + 6]
    m = np.diag(POLAR_SIGN)
    for r in Rotation.random(5, random_state=1).as_matrix():
        six = r[:, :2].T.reshape(6)
        mirrored = (m @ r @ m)[:, :2].T.reshape(6)
        assert np.allclose(six[sub_perm] * sub_sign, mirrored)


def test_phase_sampler_moves_starts_towards_failing_phases() -> None:
    """Failures at 3-4 s of clip 1 make that bin the most likely start; counts decay; state round-trips."""
    sampler = PhaseSampler(np.array([5.0, 8.0]))
    rng = np.random.default_rng(0)
    for _ in range(50):
        sampler.record(np.array([1, 0]), np.array([3.5, 1.0]), np.array([True, False]))
    assert sampler.clip_probabilities()[1] == pytest.approx(0.75)  # half uniform, half by failures
    bins = sampler.bin_probabilities(1)
    assert bins.argmax() == 3 and bins[2] > bins[0]
    clips, times = sampler.sample(400, rng, latest_start_s=np.array([4.0, 7.0]))
    assert np.mean((clips == 1) & (times >= 3.0) & (times < 4.0)) > 0.35  # uniform would give 1 / 16
    assert (times <= np.array([4.0, 7.0])[clips]).all()
    before = sampler.failures.sum()
    sampler.record(np.array([0]), np.array([1.0]), np.array([False]))
    assert sampler.failures.sum() < before
    other = PhaseSampler(np.array([5.0, 8.0]))
    other.set_state(sampler.get_state())
    assert np.array_equal(other.failures, sampler.failures)


def test_standing_through_a_turn_ends_the_episode_on_heading(tiny_clips) -> None:
    """A robot that holds still while its reference turns is terminated for heading, not left running."""
    from lwbc.motion.library import MotionClip

    base = tiny_clips[0]
    n = len(base.joint_pos)
    yaw = np.linspace(0.0, np.pi / 2, n)
    quat = np.stack([np.cos(yaw / 2), np.zeros(n), np.zeros(n), np.sin(yaw / 2)], axis=1)
    turning = MotionClip(**{**base.__dict__, "name": "turn", "root_quat_wxyz": quat})
    # 30 Hz legs hold the home pose by PD alone (at the preset's 10 Hz the robot pitches over in ~1.3 s)
    task = TrackingTask(make_task_cfg(num_envs=2, preset="tracker", randomize=False, leg_natural_freq_hz=30.0),
                        [turning])
    task.reset(np.arange(2), clip=np.zeros(2, dtype=np.int64), time_s=np.zeros(2))
    heading = 0.0
    for _ in range(int(n * 0.9)):
        result = task.step_targets(np.tile(task.home, (2, 1)))
        heading = max(heading, result.log["Termination/heading"])
        if result.terminated.any():
            break
    assert result.terminated.all() and heading == 1.0
    task.close()


def test_a_robot_left_behind_by_a_walking_reference_ends_on_drift_at_0_35_m(tiny_clips) -> None:
    """The tracker preset ends an episode once the pelvis is 0.35 m (horizontally) from its
    reference's: before the evaluation's keypoint rule would fail it, not after."""
    from lwbc.motion.library import MotionClip
    from lwbc.tasks.config import TRACKER_MAX_ANCHOR_DRIFT_M

    base = tiny_clips[0]
    n = len(base.joint_pos)
    shift = np.zeros((n, 3))
    # the reference stands for 0.2 s (the robot starts at rest), then walks at 1 m/s; the robot's
    # targets stay at the home pose
    shift[:, 0] = np.clip(np.arange(n) / base.fps - 0.2, 0.0, None)
    walking = MotionClip(**{**base.__dict__, "name": "walk", "root_pos_w": base.root_pos_w + shift,
                            "keypoint_pos_w": base.keypoint_pos_w + shift[:, None, :]})
    task = TrackingTask(make_task_cfg(num_envs=2, preset="tracker", randomize=False, leg_natural_freq_hz=30.0),
                        [walking])
    assert task.cfg.max_anchor_drift_m == TRACKER_MAX_ANCHOR_DRIFT_M == 0.35
    task.reset(np.arange(2), clip=np.zeros(2, dtype=np.int64), time_s=np.zeros(2))
    for _ in range(n - 2):
        ref_xy = task.ref.frame(task.clip, task.time_s).root_pos_w[0, :2]
        gap_m = float(np.linalg.norm(task.sim.sensor_base_pos_w[0, :2] - ref_xy))
        robot_travel_m = float(np.linalg.norm(task.sim.sensor_base_pos_w[0, :2]))  # before the step's auto-reset
        result = task.step_targets(np.tile(task.home, (2, 1)))
        if result.terminated.any():
            break
    assert result.terminated.all() and result.log["Termination/drift"] == 1.0
    assert 0.33 < gap_m <= 0.37  # it fired as the gap passed 0.35 m (one step moves the reference 2 cm)
    assert robot_travel_m < 0.1  # the robot stood; the reference walked away from it
    task.close()


def test_tracker_task_rejects_weights_of_another_preset() -> None:
    """A paper weight table given to the tracker preset names the unknown and missing terms."""
    from lwbc.tasks.rewards import REWARD_WEIGHTS

    with pytest.raises(LwbcError, match="missing"):
        make_task_cfg(num_envs=1, preset="tracker", reward_weights=tuple(REWARD_WEIGHTS.items()))


def test_configs_saved_before_the_new_fields_still_compare_equal() -> None:
    """A saved paper configuration without the tracker-era fields upgrades to today's default."""
    current = cfg_to_json(make_teacher_train_cfg())
    old = json.loads(json.dumps(current))
    for key in ("schedule", "std_range", "collect_torch_threads"):
        old.pop(key)
    for key in ("preset", "observation", "leg_natural_freq_hz", "adaptive_sampling"):
        old["task"].pop(key)
    assert upgrade_config(old, current) == current


def test_a_tracker_state_saved_before_a_new_reward_term_loads_with_its_old_behaviour() -> None:
    """A stored tracker configuration without ``residual_magnitude`` gets it at weight 0 (what that
    run trained with), not the preset's weight today: it loads, and resumes only where 0 is asked for."""
    from lwbc.train.teacher_cfg import _learning_config, _upgraded, cfg_from_json

    def with_residual_weight(weight: float) -> dict:
        weights = tuple((k, weight if k == "residual_magnitude" else w)
                        for k, w in make_task_cfg(1, preset="tracker").reward_weights)
        return cfg_to_json(make_teacher_train_cfg(preset="tracker", task_overrides={"reward_weights": weights}))

    old = with_residual_weight(0.0)
    old["task"]["reward_weights"] = [[k, w] for k, w in old["task"]["reward_weights"] if k != "residual_magnitude"]
    assert dict(cfg_from_json(old).task.reward_weights)["residual_magnitude"] == 0.0
    assert _learning_config(_upgraded(old)) == _learning_config(with_residual_weight(0.0))
    assert _learning_config(_upgraded(old)) != _learning_config(cfg_to_json(make_teacher_train_cfg(preset="tracker")))


def test_non_finite_parameters_stop_training(tiny_clips, tmp_path) -> None:
    """check_for_nan takes effect in lwbc's loop: a NaN weight raises one LwbcError."""
    cfg = make_teacher_train_cfg(num_envs=4, preset="tracker", num_steps_per_env=4, num_mini_batches=1)
    trainer = TeacherTrainer(cfg, tiny_clips, tmp_path / "run", "tiny")
    check_finite(trainer.runner.alg)
    with torch.no_grad():
        next(trainer.runner.alg.actor.parameters()).view(-1)[0] = float("nan")
    with pytest.raises(LwbcError, match="non-finite"):
        check_finite(trainer.runner.alg)
    trainer.close()


def test_tracker_teacher_trains_logs_rsl_rl_tags_and_exports_its_contract(tiny_clips, tmp_path) -> None:
    """One iteration: standard rsl-rl tags logged; the exported checkpoint records the 204-d reference,
    10 Hz legs and per-joint action scales, and reproduces the actor's mean action."""
    from lwbc.policies.checkpoint import read_checkpoint
    from lwbc.policies.loading import build_module

    cfg = make_teacher_train_cfg(num_envs=4, preset="tracker", num_steps_per_env=4, num_mini_batches=1)
    trainer = TeacherTrainer(cfg, tiny_clips, tmp_path / "run", "tiny")
    trainer.train(2, progress=False, cpu_budget_s=1e-9)
    assert trainer.iteration == 1  # the CPU budget stops after the first iteration
    row = trainer.history[-1]
    for tag in ("Train/mean_reward", "Loss/learning_rate", "Policy/mean_std", "Perf/total_fps",
                "Policy/std_legs", "cpu_s_total"):
        assert tag in row, tag
    assert row["Loss/learning_rate"] == pytest.approx(3e-4)
    meta, state = read_checkpoint(trainer.export_policy(tmp_path / "teacher.pt"))
    contract = meta["contract"]
    assert contract["leg_natural_freq_hz"] == 10.0 and len(set(contract["action_scale"])) > 1
    assert sum(n for _, n in contract["layouts"]["reference"]) == 204
    module = build_module(meta, state)
    obs = trainer.env.get_observations()
    with torch.no_grad():
        expected = trainer.runner.alg.actor(obs)
        got = module(obs["policy"][:, :175], obs["policy"][:, 175:])
    assert torch.allclose(got, expected, atol=1e-6)
    trainer.close()


def test_students_distil_a_tracker_teacher_on_its_robot_and_observation(tiny_clips, tmp_path) -> None:
    """The distillation task takes gains, observation set and scales from the teacher's contract; a
    paper-configured task is refused, and the student's contract records the 10 Hz legs."""
    import dataclasses

    from lwbc.text import make_text_encoder
    from lwbc.train.student import StudentTrainer, make_student_train_cfg
    from lwbc.train.student_run import teacher_task_settings

    cfg = make_teacher_train_cfg(num_envs=4, preset="tracker", num_steps_per_env=4, num_mini_batches=1)
    trainer = TeacherTrainer(cfg, tiny_clips, tmp_path / "run", "tiny")
    trainer.train(1, progress=False)
    teacher = str(trainer.export_policy(tmp_path / "teacher.pt"))
    trainer.close()
    scale, teacher_task = teacher_task_settings(teacher)
    assert teacher_task["observation"] == "tracker" and teacher_task["leg_natural_freq_hz"] == 10.0
    # distilled under the pushes and offsets the teacher learnt under, not the paper's one push per 10-15 s
    assert teacher_task["randomization"] == cfg.task.randomization
    assert teacher_task["randomization"].push_interval_s == (1.0, 3.0)
    clips = [dataclasses.replace(c, captions=("a robot moves",)) for c in tiny_clips]
    kw = dict(num_envs=4, steps_per_iteration=4, buffer_capacity=32, batch_size=8, torch_threads=1)
    student_cfg = make_student_train_cfg("mlp", "compact", action_scale_rad=scale, teacher_task=teacher_task, **kw)
    student = StudentTrainer(student_cfg, clips, teacher, make_text_encoder("hashing"), tmp_path / "s", "tiny")
    student.train(1, progress=False)
    assert student.contract.leg_natural_freq_hz == 10.0
    assert student.task.cfg.randomization.push_interval_s == (1.0, 3.0)
    assert student.task.cfg.randomization.default_joint_pos_offset_rad == (-0.01, 0.01)
    student.close()
    with pytest.raises(LwbcError, match="action scale|needs the task"):
        StudentTrainer(make_student_train_cfg("mlp", "compact", **kw), clips, teacher, make_text_encoder("hashing"),
                       tmp_path / "s2", "tiny")


def test_a_student_is_distilled_under_its_teachers_pushes_unless_asked_otherwise(tiny_clips, tmp_path,
                                                                          monkeypatch) -> None:
    """``train_student`` distils under the teacher's randomisation (pushes every 1-3 s for the
    tracker preset) unless asked for the paper's; a CPU budget stops the run early and still exports it."""
    import dataclasses

    import lwbc.train.run as run_module
    from lwbc.train.student_run import train_student

    cfg = make_teacher_train_cfg(num_envs=4, preset="tracker", num_steps_per_env=4, num_mini_batches=1)
    trainer = TeacherTrainer(cfg, tiny_clips, tmp_path / "run", "tiny")
    trainer.train(1, progress=False)
    teacher = str(trainer.export_policy(tmp_path / "teacher.pt"))
    trainer.close()
    clips = [dataclasses.replace(c, captions=("a robot moves",)) for c in tiny_clips]
    monkeypatch.setattr(run_module, "resolve_motions", lambda motions: (clips, "tiny"))
    kw = dict(teacher=teacher, arch="mlp", encoder="hashing", preset="compact", motions="tiny", num_envs=4,
              steps_per_iteration=4, buffer_capacity=32, batch_size=8, torch_threads=1)
    pushes = {}
    for flag in ("paper", "teacher"):
        out = tmp_path / f"student_{flag}"
        result = train_student(out=str(out), iterations=50, randomization=flag, cpu_minutes=1e-4, **kw)
        assert result["iterations"] == 1 and result["cpu_s"] > 0  # the budget ends it after one iteration
        saved = json.loads(torch.load(out / "checkpoints" / "train_000001.pt", weights_only=True)["config_json"])
        pushes[flag] = tuple(saved["task"]["randomization"]["push_interval_s"])
    assert pushes == {"paper": (10.0, 15.0), "teacher": (1.0, 3.0)}
    with pytest.raises(LwbcError, match="student randomisation"):
        train_student(out=str(tmp_path / "bad"), iterations=1, randomization="none", **kw)


def test_resume_on_an_empty_folder_and_init_from_a_policy_checkpoint_are_refused(tiny_clips, tmp_path) -> None:
    """--resume with nothing to resume, and --init-from a policy checkpoint, each give one clear error."""
    from lwbc.train.run import train_with_resume

    cfg = make_teacher_train_cfg(num_envs=2, num_steps_per_env=2, num_mini_batches=1)
    trainer = TeacherTrainer(cfg, tiny_clips, tmp_path / "empty", "tiny")
    with pytest.raises(LwbcError, match="holds no training state"):
        train_with_resume(trainer, True, 1, tmp_path / "empty" / "teacher.pt")
    other = TeacherTrainer(cfg, tiny_clips, tmp_path / "run", "tiny")
    other.train(1, progress=False)
    policy = other.export_policy(tmp_path / "teacher.pt")
    with pytest.raises(LwbcError, match="not a teacher training state \\(a policy checkpoint\\)"):
        other.warm_start(policy)
    other.close()
