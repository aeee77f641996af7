"""A training state's actor exported as a policy checkpoint equals what the run itself exports."""

from __future__ import annotations

import json

import pytest
import torch

from lwbc.errors import LwbcError
from lwbc.policies.checkpoint import read_checkpoint
from lwbc.train.snapshot import export_teacher_state
from lwbc.train.teacher import TeacherTrainer, make_teacher_train_cfg
from lwbc.train.teacher_cfg import cfg_from_json, cfg_to_json


@pytest.mark.parametrize("preset", ["paper", "tracker"])
def test_the_stored_configuration_reads_back_as_the_same_dataclass(preset) -> None:
    cfg = make_teacher_train_cfg(num_envs=8, seed=3, preset=preset, task_overrides={"max_anchor_drift_m": 0.35})
    assert cfg_from_json(cfg_to_json(cfg)) == cfg
    with pytest.raises(LwbcError, match="TaskCfg field.*anchor_drift"):
        cfg_from_json({**cfg_to_json(cfg), "task": {**cfg_to_json(cfg)["task"], "anchor_drift": 1.0}})


def test_a_state_exports_the_checkpoint_the_run_writes(tiny_clips, tmp_path) -> None:
    cfg = make_teacher_train_cfg(num_envs=4, seed=0, preset="tracker", num_steps_per_env=4, save_interval=2,
                                 num_mini_batches=1, num_learning_epochs=1)
    trainer = TeacherTrainer(cfg, tiny_clips, tmp_path / "run", "tiny")
    trainer.train(2, progress=False)
    direct = trainer.export_policy(tmp_path / "direct.pt")
    trainer.train(3, progress=False)  # the run moves on; the state of iteration 2 stays what it was
    trainer.close()

    result = export_teacher_state(tmp_path / "run" / "checkpoints" / "train_000002.pt", tmp_path / "snap.pt")
    assert result["iteration"] == 2 and result["motions"] == "tiny"
    meta_a, state_a = read_checkpoint(direct)
    meta_b, state_b = read_checkpoint(tmp_path / "snap.pt")
    assert state_a.keys() == state_b.keys() and all(torch.equal(state_a[k], state_b[k]) for k in state_a)
    strip = ("source", "sha256", "created")
    assert json.dumps({k: v for k, v in meta_a.items() if k not in strip}, sort_keys=True) == \
        json.dumps({k: v for k, v in meta_b.items() if k not in strip}, sort_keys=True)
    # a run folder means its newest state
    assert export_teacher_state(tmp_path / "run", tmp_path / "newest.pt")["iteration"] == 3


def test_export_refuses_a_policy_checkpoint_and_an_output_onto_its_input(tiny_clips, tmp_path) -> None:
    from lwbc.cli import main

    cfg = make_teacher_train_cfg(num_envs=4, seed=0, num_steps_per_env=4, save_interval=1,
                                 num_mini_batches=1, num_learning_epochs=1)
    trainer = TeacherTrainer(cfg, tiny_clips, tmp_path / "run", "tiny")
    trainer.train(1, progress=False)
    policy = trainer.export_policy(tmp_path / "teacher.pt")
    trainer.close()
    state = tmp_path / "run" / "checkpoints" / "train_000001.pt"
    before = state.read_bytes()
    with pytest.raises(LwbcError, match="not a teacher training state"):
        export_teacher_state(policy, tmp_path / "x.pt")
    with pytest.raises(LwbcError, match="one of this command's inputs"):
        export_teacher_state(state, state)
    assert state.read_bytes() == before
    assert main(["export", "--state", str(state)]) == 2  # --checkpoint missing: one line, exit 2
    assert main(["export", "--state", str(state), "--checkpoint", str(tmp_path / "y.pt"),
                 "--onnx", str(tmp_path / "y.onnx")]) == 2
    assert main(["export", "--state", str(state), "--checkpoint", str(tmp_path / "y.pt")]) == 0
    assert read_checkpoint(tmp_path / "y.pt")[0]["kind"] == "teacher"
