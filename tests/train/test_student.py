"""DAgger distillation on tiny clips: labels, the acting policy, learning, relative tracking, resume, export."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import torch

from lwbc.errors import LwbcError
from lwbc.policies.activations import FastELU
from lwbc.text import make_text_encoder
from lwbc.train.relative import RelativeTracker
from lwbc.train.student import StudentTrainer, make_student_train_cfg
from lwbc.train.teacher import TeacherTrainer, make_teacher_train_cfg


@pytest.fixture(scope="module")
def teacher_ckpt(tiny_clips, tmp_path_factory) -> str:
    out = tmp_path_factory.mktemp("teacher")
    cfg = make_teacher_train_cfg(num_envs=4, seed=0, num_steps_per_env=8, num_mini_batches=2, num_learning_epochs=1)
    trainer = TeacherTrainer(cfg, tiny_clips, out / "run", "tiny")
    trainer.train(1, progress=False)
    path = trainer.export_policy(out / "teacher.pt")
    trainer.close()
    return str(path)


@pytest.fixture(scope="module")
def captioned_clips(tiny_clips) -> list:
    clips = []
    for clip, texts in zip(tiny_clips, [("a robot waves", "wave the left arm"), ("sway side to side", "rock gently")]):
        # the curriculum starts on easy clips only; both should be drawn
        clips.append(dataclasses.replace(clip, captions=texts, difficulty="easy"))
    return clips


def _cfg(arch: str = "cvae", **overrides: object):
    kw = dict(num_envs=4, seed=0, steps_per_iteration=8, buffer_capacity=96, batch_size=32, save_interval=2,
              torch_threads=1)
    kw.update(overrides)
    return make_student_train_cfg(arch, "compact", **kw)


def _trainer(tiny_clips, teacher_ckpt, out, arch: str = "cvae", encoder=None, **overrides: object) -> StudentTrainer:
    return StudentTrainer(_cfg(arch, **overrides), tiny_clips, teacher_ckpt, encoder or make_text_encoder("hashing"),
                          out, "tiny")


def test_labels_are_the_teachers_absolute_targets_in_raw_units(tiny_clips, teacher_ckpt, tmp_path) -> None:
    """The buffer pairs each visited state with the teacher's reference-residual targets."""
    tr = _trainer(tiny_clips, teacher_ckpt, tmp_path, relative_tracking=False)
    obs = torch.from_numpy(tr.task.observation())
    with torch.no_grad():
        raw = tr.teacher(obs[:, :175], obs[:, 175:]).numpy().astype(np.float64)
    expected = (tr.task.targets_from_action(raw) - tr._offset) / tr._scale
    tr.collect_step()
    assert len(tr.buffer) == 4
    assert np.allclose(tr.buffer.oldest_first()["teacher_action"], expected, atol=1e-5)
    for net in (tr.teacher, tr.student):  # DAgger runs the fast ELU in both networks
        assert not any(isinstance(m, torch.nn.ELU) for m in net.modules())
        assert any(isinstance(m, FastELU) for m in net.modules())
    tr.close()


def test_the_student_acts_unless_beta_hands_control_to_the_teacher(tiny_clips, teacher_ckpt, tmp_path) -> None:
    """DAgger steps the worlds with the student's targets; beta = 1 applies the teacher's instead."""
    applied = {}
    for beta in (0.0, 1.0):
        tr = _trainer(tiny_clips, teacher_ckpt, tmp_path / str(beta))
        tr.collect_step(beta=beta)
        label_rad = tr._offset + tr._scale * tr.buffer.oldest_first()["teacher_action"]
        applied[beta] = np.abs(tr.task.sim.last_targets - label_rad).max()
        tr.close()
    assert applied[1.0] < 1e-5 < applied[0.0]


@pytest.mark.parametrize("arch", ["cvae", "mlp"])
def test_loss_decreases_over_updates_on_a_fixed_batch(tiny_clips, teacher_ckpt, tmp_path, arch) -> None:
    """The distillation loss and its gradient step actually fit the teacher's actions."""
    tr = _trainer(tiny_clips, teacher_ckpt, tmp_path, arch=arch, learning_rate=1e-3)
    for _ in range(8):
        tr.collect_step()
    batch = tr.buffer.sample(32, np.random.default_rng(0))
    torch.manual_seed(0)
    losses = [tr.update_on_batch(batch) for _ in range(15)]
    assert losses[-1]["action_mse"] < 0.5 * losses[0]["action_mse"]
    assert (losses[0]["kl"] > 0) == (arch == "cvae")
    tr.close()


def test_relative_tracker_reanchors_to_the_displacement_a_window_ago() -> None:
    """offset(t) = d(t - window), with the reset state standing in early in the episode."""
    tracker = RelativeTracker(2, window_steps=3, every_step=True)
    tracker.reset(np.arange(2), np.zeros((2, 2)))
    diffs = [np.array([[0.1 * k, 0.0], [0.0, -0.2 * k]]) for k in range(1, 8)]
    offsets = [tracker.update(d) for d in diffs]
    assert np.allclose(offsets[2], 0.0)         # fewer than 3 steps since reset: the reset state
    assert np.allclose(offsets[6], diffs[3])    # 3 steps back
    held = RelativeTracker(1, window_steps=3, every_step=False)
    held.reset(np.arange(1), np.zeros((1, 2)))
    got = [held.update(np.array([[float(k), 0.0]]))[0, 0] for k in range(1, 8)]
    assert got == [0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 4.0]  # renewed once per window


@pytest.mark.parametrize("relative", [True, False])
def test_a_drifting_robots_reference_follows_it_only_with_relative_tracking(tiny_clips, teacher_ckpt, tmp_path,
                                                                          relative) -> None:
    """Relative tracking re-anchors the teacher's reference to where the robot went (No-Rel does not)."""
    tr = _trainer(tiny_clips, teacher_ckpt, tmp_path, relative_tracking=relative, relative_window_s=0.1,
                  randomize=False)
    sim = tr.task.sim
    shift = np.array([0.3, -0.2, 0.0])
    qpos, qvel = sim.qpos.copy(), sim.qvel.copy()
    qpos[:, :3] += shift  # the robot has drifted away from its reference
    sim.reset(np.arange(4), qpos=qpos, qvel=qvel)
    for _ in range(8):
        tr.collect_step(beta=1.0)
    assert (tr.task.episode_steps == 8).all()  # no reset undid the drift
    ref_root = tr.task.ref.frame(tr.task.clip, tr.task.time_s).root_pos_w + tr.task.ref_offset_w
    gap_m = np.linalg.norm((sim.base_pos_w - ref_root)[:, :2], axis=1)
    if relative:
        assert gap_m.max() < 0.08 and np.allclose(tr.task.ref_offset_w[:, :2], shift[:2], atol=0.08)
    else:
        assert gap_m.min() > 0.3 and np.all(tr.task.ref_offset_w == 0.0)
    tr.close()


def test_captions_come_from_the_worlds_clip_and_are_redrawn_at_resets(captioned_clips, teacher_ckpt,
                                                                     tmp_path) -> None:
    """Each world is commanded with one of its own clip's captions, drawn again whenever it resets."""
    tr = _trainer(captioned_clips, teacher_ckpt, tmp_path)
    seen, resets = set(), 0
    for _ in range(155):  # a 3 s clip runs out within 3 s of any start, so every world resets
        tr.collect_step(beta=1.0)
        resets += int((tr.task.episode_steps == 0).sum())
        for clip, caption in zip(tr.task.clip, tr.world_caption):
            assert tr.captions[caption] in captioned_clips[clip].captions
            seen.add(tr.captions[caption])
    assert resets >= 4 and seen == {t for c in captioned_clips for t in c.captions}
    commanded = tr.world_caption.copy()
    tr.collect_step(beta=1.0)
    assert np.array_equal(tr.buffer.oldest_first()["caption"][-4:], commanded)  # stored with its pair
    tr.close()


def test_the_text_standardiser_is_fitted_on_the_commands_the_worlds_act_on(captioned_clips, teacher_ckpt,
                                                                           tmp_path) -> None:
    """Every collected step folds each world's caption embedding into the student's text statistics."""
    tr = _trainer(captioned_clips, teacher_ckpt, tmp_path)
    commanded = tr.text_table[tr.world_caption]
    tr.collect_step()
    norm = tr.student.text_normalizer
    assert norm.count.item() == tr.task.num_envs
    assert np.allclose(norm.mean.numpy(), commanded.mean(0), atol=1e-6)
    tr.close()


def test_resume_continues_bit_for_bit(captioned_clips, teacher_ckpt, tmp_path) -> None:
    """2 + 2 iterations from a training state give exactly the weights of 4 in one go."""
    # 40 steps per iteration: worlds reset (new clips, captions, histories) before the state is saved
    a = _trainer(captioned_clips, teacher_ckpt, tmp_path / "a", steps_per_iteration=40)
    a.train(4, progress=False)
    weights = {k: v.clone() for k, v in a.student.state_dict().items()}
    a.close()
    b = _trainer(captioned_clips, teacher_ckpt, tmp_path / "b", steps_per_iteration=40)
    b.train(2, progress=False)
    fresh_captions = b.world_caption.copy()
    b.close()
    c = _trainer(captioned_clips, teacher_ckpt, tmp_path / "b", steps_per_iteration=40)
    assert not np.array_equal(c.world_caption, fresh_captions)  # the state really moved on since the start
    c.load(c.latest_checkpoint())
    assert c.iteration == 2
    c.train(4, progress=False)
    for key, value in c.student.state_dict().items():
        assert torch.equal(value, weights[key]), key
    assert len(c.log_history) == 4 and (tmp_path / "b" / "tb").is_dir()
    cpu = [row["cpu_s_total"] for row in c.log_history]  # CPU time adds up across the resume
    assert all(later > earlier for earlier, later in zip(cpu, cpu[1:])) and cpu[0] > 0
    c.close()


def test_resume_refuses_another_text_encoder(tiny_clips, teacher_ckpt, tmp_path) -> None:
    """A run trained with one encoder cannot silently continue with another."""
    a = _trainer(tiny_clips, teacher_ckpt, tmp_path)
    a.train(1, progress=False)
    path = a.latest_checkpoint()
    a.close()
    b = _trainer(tiny_clips, teacher_ckpt, tmp_path, encoder=make_text_encoder("hashing", dim=32))
    with pytest.raises(LwbcError, match="trained with text encoder 'hashing:64'.*--encoder hashing"):
        b.load(path)
    b.close()


def test_exported_student_loads_and_acts(tiny_clips, teacher_ckpt, tmp_path) -> None:
    """The final checkpoint is self-describing: load_policy rebuilds it and it outputs joint targets."""
    from lwbc.policies.loading import load_policy

    tr = _trainer(tiny_clips, teacher_ckpt, tmp_path)
    tr.train(1, progress=False)
    path = tr.export_policy(tmp_path / "cvae.pt")
    proprio = tr.task.sim.proprio_obs().astype(np.float32)
    tr.close()
    encoder = make_text_encoder("hashing")
    policy = load_policy(path, encoder=encoder)
    targets = policy.act({"proprio": proprio, "text": "stand wave"})
    with torch.no_grad():
        raw = policy.module(torch.from_numpy(np.repeat(proprio[:, None], 20, axis=1)),
                            torch.from_numpy(np.repeat(encoder.encode(["stand wave"]), 4, axis=0)),
                            torch.from_numpy(proprio)).numpy()
    assert policy.kind == "cvae" and policy.meta["text_encoder"]["id"] == "hashing:64"
    assert np.allclose(targets, policy.contract.to_targets(raw), atol=1e-5)
    assert policy.meta["train_config"]["relative_tracking"] is True


def test_a_student_checkpoint_is_refused_as_teacher(tiny_clips, teacher_ckpt, tmp_path) -> None:
    """--teacher must point at a teacher: a student checkpoint gets a clear message."""
    tr = _trainer(tiny_clips, teacher_ckpt, tmp_path / "run")
    student_path = tr.export_policy(tmp_path / "mlp_or_cvae.pt")
    tr.close()
    with pytest.raises(LwbcError, match="is a cvae checkpoint; --teacher needs a teacher checkpoint"):
        _trainer(tiny_clips, str(student_path), tmp_path / "other")


def test_run_train_student_writes_a_student_and_resumes(tiny_clips, teacher_ckpt, tmp_path, monkeypatch,
                                                        capsys) -> None:
    """The CLI entry point trains, reports JSON, refuses to overwrite a run and resumes it."""
    import lwbc.train.run as run_module
    from lwbc.cli.train import run_train_student

    monkeypatch.setattr(run_module, "resolve_motions", lambda motions: (tiny_clips, "tiny"))
    kw = dict(teacher=teacher_ckpt, arch="mlp", encoder="hashing", preset="compact", motions="tiny",
              out=str(tmp_path / "run"), num_envs=4, save_interval=1, as_json=True, steps_per_iteration=4,
              buffer_capacity=64, batch_size=32, torch_threads=1)
    assert run_train_student(iterations=1, **kw) == 0
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert result["iterations"] == 1 and result["checkpoint"].endswith("mlp.pt")
    with pytest.raises(LwbcError, match="already holds a run"):
        run_train_student(iterations=2, **kw)
    assert run_train_student(iterations=2, resume=True, **kw) == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["iterations"] == 2


def test_the_dagger_mixture_is_set_from_the_command_line(monkeypatch, capsys) -> None:
    """--beta-start / --beta-iterations reach the trainer's configuration; a probability outside
    [0, 1] is one line and exit status 2, before anything is trained."""
    import lwbc.cli.train as cli_train
    from lwbc.cli import main

    seen: dict = {}
    monkeypatch.setattr(cli_train, "run_train_student", lambda **kw: seen.update(kw) or 0)
    assert main(["train", "student", "--teacher", "teacher", "--out", "x", "--beta-start", "1",
                 "--beta-iterations", "200"]) == 0
    assert seen["beta_start"] == 1.0 and seen["beta_iterations"] == 200
    seen.clear()
    assert main(["train", "student", "--teacher", "teacher", "--out", "x"]) == 0
    assert "beta_start" not in seen and "beta_iterations" not in seen
    from lwbc.train.student_cfg import make_student_train_cfg

    with pytest.raises(LwbcError, match="beta_start must be in"):
        make_student_train_cfg(beta_start=1.5, beta_iterations=10)


def test_buffer_updates_learning_rate_and_kl_weight_are_set_from_the_command_line(monkeypatch) -> None:
    """--buffer-rows / --updates-per-iteration / --learning-rate / --kl-weight reach the configuration."""
    import lwbc.cli.train as cli_train
    from lwbc.cli import main

    seen: dict = {}
    monkeypatch.setattr(cli_train, "run_train_student", lambda **kw: seen.update(kw) or 0)
    assert main(["train", "student", "--teacher", "teacher", "--out", "x", "--buffer-rows", "65536",
                 "--updates-per-iteration", "16", "--learning-rate", "1e-4", "--kl-weight", "0.01"]) == 0
    assert (seen["buffer_capacity"], seen["updates_per_iteration"]) == (65536, 16)
    assert (seen["learning_rate"], seen["lambda_kl"]) == (1e-4, 0.01)
    assert "text_normalization" not in seen
    assert main(["train", "student", "--teacher", "teacher", "--out", "x", "--no-text-normalization"]) == 0
    assert seen["text_normalization"] is False
    from lwbc.policies.students import make_student_cfg

    assert not make_student_cfg("cvae", "compact", 32, text_normalization=False).text_normalization


def test_a_fixed_number_of_updates_draws_batches_from_the_whole_buffer(tiny_clips, teacher_ckpt, tmp_path) -> None:
    """With updates_per_iteration the learning cost of an iteration does not grow with the buffer."""
    tr = _trainer(tiny_clips, teacher_ckpt, tmp_path, buffer_capacity=96, batch_size=8, updates_per_iteration=3)
    for _ in range(2):
        row = tr.iterate()
    assert row["updates"] == 3.0 and len(tr.buffer) == 64
    tr.close()
    epoch = _trainer(tiny_clips, teacher_ckpt, tmp_path / "epoch", buffer_capacity=96, batch_size=8)
    epoch.iterate()
    assert epoch.iterate()["updates"] == 8.0  # one pass: 64 rows / 8
    epoch.close()


def test_clip_start_share_reaches_the_distillation_task(tiny_clips, teacher_ckpt, tmp_path, monkeypatch,
                                                        capsys) -> None:
    """--clip-start-share lands in the run's task (and the exported student's record); a value
    outside [0, 1] is one line and exit status 2, before anything is trained."""
    import lwbc.train.run as run_module
    from lwbc.cli import main
    from lwbc.cli.train import run_train_student
    from lwbc.policies.checkpoint import read_checkpoint

    monkeypatch.setattr(run_module, "resolve_motions", lambda motions: (tiny_clips, "tiny"))
    kw = dict(teacher=teacher_ckpt, arch="mlp", encoder="hashing", preset="compact", motions="tiny",
              out=str(tmp_path / "run"), num_envs=4, save_interval=1, as_json=True, steps_per_iteration=4,
              buffer_capacity=64, batch_size=32, torch_threads=1)
    assert run_train_student(iterations=1, clip_start_share=0.5, **kw) == 0
    ckpt = json.loads(capsys.readouterr().out.strip().splitlines()[-1])["checkpoint"]
    assert read_checkpoint(ckpt)[0]["train_config"]["task"]["clip_start_share"] == 0.5
    assert main(["train", "student", "--teacher", teacher_ckpt, "--out", str(tmp_path / "bad"),
                 "--clip-start-share", "1.5"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--clip-start-share must be within [0, 1]" in err[0]
    assert not (tmp_path / "bad").exists()


def test_new_students_start_half_their_episodes_at_the_clip_start_unless_told(monkeypatch) -> None:
    """The default is the A/B's winning share; --clip-start-share 0 gives the runs made before it."""
    import inspect

    import lwbc.cli.train as cli_train
    from lwbc.cli import main
    from lwbc.train.student_run import STUDENT_CLIP_START_SHARE, train_student

    assert inspect.signature(train_student).parameters["clip_start_share"].default == STUDENT_CLIP_START_SHARE == 0.5
    seen: dict = {}
    monkeypatch.setattr(cli_train, "run_train_student", lambda **kw: seen.update(kw) or 0)
    assert main(["train", "student", "--teacher", "teacher", "--out", "x"]) == 0
    assert "clip_start_share" not in seen
    assert main(["train", "student", "--teacher", "teacher", "--out", "x", "--clip-start-share", "0"]) == 0
    assert seen["clip_start_share"] == 0.0
