"""PPO teacher training on tiny clips: iterations run, checkpoints resume exactly, symmetry hooks."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict

from lwbc.errors import LwbcError
from lwbc.policies.activations import FastELU
from lwbc.train.teacher import TeacherTrainer, make_teacher_train_cfg
from lwbc.train.vecenv import mirror_augmentation


def _cfg():
    return make_teacher_train_cfg(num_envs=4, seed=0, randomize=True, num_steps_per_env=8,
                                  save_interval=2, num_mini_batches=2, num_learning_epochs=1)


def test_two_iterations_then_resume_equals_an_uninterrupted_run(tiny_clips, tmp_path) -> None:
    """Exact resume: 2 + 2 iterations from a checkpoint give the same weights as 4 in one go."""
    a = TeacherTrainer(_cfg(), tiny_clips, tmp_path / "a", "tiny")
    a.train(4, progress=False)
    weights_a = a.runner.alg.actor.state_dict()
    a.close()

    b = TeacherTrainer(_cfg(), tiny_clips, tmp_path / "b", "tiny")
    b.train(2, progress=False)
    b.close()
    c = TeacherTrainer(_cfg(), tiny_clips, tmp_path / "b", "tiny")
    c.load(c.latest_checkpoint())
    assert c.iteration == 2
    c.train(4, progress=False)
    for key, value in c.runner.alg.actor.state_dict().items():
        assert torch.equal(value, weights_a[key]), key
    assert len(c.history) == 4 and "Reward/keypoint_tracking" in c.history[-1]
    c.close()


def test_mirror_augmentation_doubles_the_batch_and_is_an_involution() -> None:
    """rsl-rl's symmetry extension gets [original; mirrored] and mirroring twice returns the input."""
    obs = TensorDict({"policy": torch.randn(5, 316)}, batch_size=[5])
    act = torch.randn(5, 27)
    aug_obs, aug_act = mirror_augmentation(obs=obs, actions=act)
    assert aug_obs["policy"].shape == (10, 316) and aug_act.shape == (10, 27)
    twice_obs, twice_act = mirror_augmentation(obs=TensorDict({"policy": aug_obs["policy"][5:]}, batch_size=[5]),
                                               actions=aug_act[5:])
    assert torch.allclose(twice_obs["policy"][5:], obs["policy"]) and torch.allclose(twice_act[5:], act)


def test_exported_teacher_checkpoint_reproduces_the_actor(tiny_clips, tmp_path) -> None:
    """The shipped-format teacher checkpoint gives the rsl-rl actor's mean action."""
    from lwbc.policies.checkpoint import read_checkpoint
    from lwbc.policies.loading import build_module

    trainer = TeacherTrainer(_cfg(), tiny_clips, tmp_path / "run", "tiny")
    trainer.train(1, progress=False)
    path = trainer.export_policy(tmp_path / "teacher.pt")
    meta, state = read_checkpoint(path)
    module = build_module(meta, state)
    obs = trainer.env.get_observations()
    with torch.no_grad():
        expected = trainer.runner.alg.actor(obs)
        got = module(obs["policy"][:, :175], obs["policy"][:, 175:])
    assert meta["kind"] == "teacher" and torch.allclose(got, expected, atol=1e-6)
    # Training runs the fast ELU; the shipped checkpoint keeps torch's, so evaluation is unchanged.
    for net in (trainer.runner.alg.actor, trainer.runner.alg.critic):
        assert any(isinstance(m, FastELU) for m in net.modules())
        assert not any(isinstance(m, torch.nn.ELU) for m in net.modules())
    assert any(isinstance(m, torch.nn.ELU) for m in module.modules())
    trainer.close()


def test_only_the_newest_training_states_are_kept(tiny_clips, tmp_path) -> None:
    """A long run does not fill the disk: older training states are pruned after each save."""
    trainer = TeacherTrainer(_cfg(), tiny_clips, tmp_path / "run", "tiny")
    trainer.keep_checkpoints = 2
    trainer.train(8, progress=False)  # saves at 2, 4, 6, 8
    trainer.close()
    names = sorted(p.name for p in (tmp_path / "run" / "checkpoints").glob("train_*.pt"))
    assert names == ["train_000006.pt", "train_000008.pt"]


def test_a_run_can_be_extended_on_resume(tiny_clips, tmp_path) -> None:
    """Resuming with a larger total iteration count (or another checkpoint interval) is allowed."""
    a = TeacherTrainer(_cfg(), tiny_clips, tmp_path / "run", "tiny")
    a.train(2, progress=False)
    a.close()
    longer = make_teacher_train_cfg(num_envs=4, seed=0, randomize=True, num_steps_per_env=8, save_interval=5,
                                    num_mini_batches=2, num_learning_epochs=1, iterations=50)
    b = TeacherTrainer(longer, tiny_clips, tmp_path / "run", "tiny")
    b.load(b.latest_checkpoint())
    assert b.iteration == 2
    b.close()


def test_a_warm_start_carries_weights_and_history_under_new_ppo_settings(tiny_clips, tmp_path) -> None:
    """--init-from: a new run continues the parent's networks, iteration count and curve with other
    PPO settings, records its parent, and refuses a parent with another network."""
    import pytest

    from lwbc.errors import LwbcError

    parent = TeacherTrainer(_cfg(), tiny_clips, tmp_path / "parent", "tiny")
    parent.train(2, progress=False)
    weights = {k: v.clone() for k, v in parent.runner.alg.actor.state_dict().items()}
    parent.close()
    changed = make_teacher_train_cfg(num_envs=4, seed=0, randomize=True, num_steps_per_env=8, save_interval=2,
                                     num_mini_batches=1, num_learning_epochs=2, entropy_coef=0.0)
    child = TeacherTrainer(changed, tiny_clips, tmp_path / "child", "tiny")
    child.warm_start(parent.latest_checkpoint())
    assert child.iteration == 2 and len(child.history) == 2
    # onto another library the worlds start afresh, but the penalties' phase-in does not start over
    other = TeacherTrainer(changed, tiny_clips, tmp_path / "other", "another library")
    other.warm_start(parent.latest_checkpoint())
    assert other.task.env_steps_total == 2 * 8 * 4 and other.task.regulariser_scale == child.task.regulariser_scale
    other.close()
    for key, value in child.runner.alg.actor.state_dict().items():
        assert torch.equal(value, weights[key]), key
    assert child.parents[-1]["iteration"] == 2 and child.parents[-1]["config"]["entropy_coef"] == 0.001
    child.train(3, progress=False)
    child.close()
    resumed = TeacherTrainer(changed, tiny_clips, tmp_path / "child", "tiny")
    resumed.load(resumed.latest_checkpoint())
    assert resumed.parents and resumed.iteration == 3
    resumed.close()
    other = TeacherTrainer(make_teacher_train_cfg(num_envs=4, seed=0, num_steps_per_env=8, hidden_dims=(32, 32)),
                           tiny_clips, tmp_path / "other", "tiny")
    with pytest.raises(LwbcError, match="network"):
        other.warm_start(parent.latest_checkpoint())
    other.close()


def test_a_version_1_state_with_a_plain_json_log_still_resumes(tiny_clips, tmp_path) -> None:
    """States written before the log was compressed keep loading: same log, same iteration."""
    import json

    from lwbc.train.states import HISTORY_KEY, LEGACY_HISTORY_KEY, pack_history, unpack_history

    a = TeacherTrainer(_cfg(), tiny_clips, tmp_path / "a", "tiny")
    a.train(2, progress=False)
    path = a.latest_checkpoint()
    a.close()
    state = torch.load(path, weights_only=True)
    assert state["version"] == 2 and HISTORY_KEY in state and LEGACY_HISTORY_KEY not in state
    log = unpack_history(state)
    assert [row["iteration"] for row in log] == [1, 2]
    # lossless, and much smaller than the text it replaces once the log is long
    long_log = log * 500
    assert unpack_history({HISTORY_KEY: pack_history(long_log)}) == long_log
    assert pack_history(long_log).numel() < len(json.dumps(long_log)) / 4
    old = {k: v for k, v in state.items() if k != HISTORY_KEY}
    old.update(version=1, **{LEGACY_HISTORY_KEY: json.dumps(log)})
    torch.save(old, path)
    b = TeacherTrainer(_cfg(), tiny_clips, tmp_path / "a", "tiny")
    b.load(path)
    assert b.iteration == 2 and b.history == log
    b.train(3, progress=False)
    assert [row["iteration"] for row in b.history] == [1, 2, 3]
    b.close()


def test_the_regularisers_phase_in_is_set_from_the_command_line(monkeypatch) -> None:
    """--penalty-ramp-env-steps reaches the teacher's task (a huge ramp holds the penalties at 10 %);
    a negative one is refused before anything loads."""
    import lwbc.cli.train as cli_train
    from lwbc.cli import main
    from lwbc.train.run import train_teacher

    seen: dict = {}
    monkeypatch.setattr(cli_train, "run_train_teacher", lambda **kw: seen.update(kw) or 0)
    assert main(["train", "teacher", "--out", "x", "--preset", "tracker", "--penalty-ramp-env-steps", "1e15"]) == 0
    assert seen["penalty_ramp_env_steps"] == 1e15
    cfg = make_teacher_train_cfg(preset="tracker", task_overrides={"penalty_ramp_env_steps": 1e15})
    assert cfg.task.penalty_ramp_env_steps == 1e15 and cfg.task.preset == "tracker"
    with pytest.raises(LwbcError, match="penalty-ramp-env-steps must be >= 0"):
        train_teacher("builtin", "unused", 1, False, None, 0, 1, penalty_ramp_env_steps=-1.0)


def test_reward_weights_and_the_drift_limit_are_set_from_the_command_line(monkeypatch) -> None:
    """--reward-weight NAME=W replaces that term's weight only; --max-anchor-drift-m the drift
    termination; an unknown term lists the valid ones and a malformed pair is one clear error."""
    import lwbc.cli.train as cli_train
    from lwbc.cli import main
    from lwbc.tasks.terms import reward_table
    from lwbc.train.run import teacher_task_overrides, train_teacher

    seen: dict = {}
    monkeypatch.setattr(cli_train, "run_train_teacher", lambda **kw: seen.update(kw) or 0)
    assert main(["train", "teacher", "--out", "x", "--preset", "tracker", "--reward-weight", "anchor_pos=2",
                 "--reward-weight", "feet_slide=-1.5", "--max-anchor-drift-m", "0.35"]) == 0
    assert seen["reward_weights"] == {"anchor_pos": 2.0, "feet_slide": -1.5} and seen["max_anchor_drift_m"] == 0.35
    overrides = teacher_task_overrides("tracker", reward_weights=seen["reward_weights"], max_anchor_drift_m=0.35)
    cfg = make_teacher_train_cfg(preset="tracker", task_overrides=overrides)
    weights = dict(cfg.task.reward_weights)
    defaults = {name: term.weight for name, term in reward_table("tracker").items()}
    assert weights["anchor_pos"] == 2.0 and weights["feet_slide"] == -1.5
    assert {k: v for k, v in weights.items() if k not in ("anchor_pos", "feet_slide")} == \
        {k: v for k, v in defaults.items() if k not in ("anchor_pos", "feet_slide")}
    assert cfg.task.max_anchor_drift_m == 0.35
    with pytest.raises(LwbcError, match="no reward term anchor_yaw .*valid: anchor_pos"):
        train_teacher("builtin", "unused", 1, False, None, 0, 1, preset="tracker", reward_weights={"anchor_yaw": 1.0})
    with pytest.raises(LwbcError, match="max-anchor-drift-m must be positive"):
        train_teacher("builtin", "unused", 1, False, None, 0, 1, preset="tracker", max_anchor_drift_m=0.0)
    assert main(["train", "teacher", "--out", "x", "--reward-weight", "anchor_pos"]) == 2


def test_a_warm_start_under_a_fixed_schedule_takes_this_runs_learning_rate(tiny_clips, tmp_path) -> None:
    """--init-from with --learning-rate: a fixed rate is this run's setting (Adam's groups too),
    while a resumed run keeps the rate its state holds."""
    fixed = dict(num_envs=4, seed=0, randomize=True, num_steps_per_env=8, save_interval=2, schedule="fixed")
    parent = TeacherTrainer(make_teacher_train_cfg(learning_rate=3e-4, **fixed), tiny_clips, tmp_path / "p", "tiny")
    parent.train(2, progress=False)
    parent.close()
    child = TeacherTrainer(make_teacher_train_cfg(learning_rate=1e-4, **fixed), tiny_clips, tmp_path / "c", "tiny")
    child.warm_start(parent.latest_checkpoint())
    assert child.runner.alg.learning_rate == 1e-4
    assert {g["lr"] for g in child.runner.alg.optimizer.param_groups} == {1e-4}
    child.train(3, progress=False)
    child.close()
    resumed = TeacherTrainer(make_teacher_train_cfg(learning_rate=1e-4, **fixed), tiny_clips, tmp_path / "c", "tiny")
    resumed.load(resumed.latest_checkpoint())
    assert resumed.runner.alg.learning_rate == 1e-4 and resumed.parents[-1]["config"]["learning_rate"] == 3e-4
    resumed.close()


def test_the_teacher_learning_rate_is_set_from_the_command_line(monkeypatch, capsys) -> None:
    """--learning-rate reaches PPO's settings; a rate that is not positive is one line, exit status 2."""
    import lwbc.cli.train as cli_train
    from lwbc.cli import main

    seen: dict = {}
    monkeypatch.setattr(cli_train, "run_train_teacher", lambda **kw: seen.update(kw) or 0)
    assert main(["train", "teacher", "--out", "x", "--learning-rate", "1e-4"]) == 0
    assert seen["ppo_overrides"]["learning_rate"] == 1e-4
    monkeypatch.undo()
    assert main(["train", "teacher", "--out", "x", "--learning-rate", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--learning-rate must be positive" in err[0]
