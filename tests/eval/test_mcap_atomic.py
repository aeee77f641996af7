"""MCAP rollouts are written atomically: the path holds a complete recording or what it held before."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from lwbc.eval.recording import read_rollout
from lwbc.errors import LwbcError
from lwbc.eval.mcap_format import make_rollout_metadata
from lwbc.eval.mcap_log import RolloutWriter, make_mcap_log_cfg
from lwbc.robot.g1 import build_g1_model, make_g1_cfg
from lwbc.robot.joints import JOINT_NAMES_27

OLD = b"\x89MCAP0\r\n an earlier recording"
COMMAND = {"text": "stand", "index": 0, "start_s": 0.0, "duration_s": 0.1}


@pytest.fixture(scope="module")
def model():
    return build_g1_model(make_g1_cfg(27))


def _writer(model, path: Path) -> RolloutWriter:
    return RolloutWriter(path, model, make_rollout_metadata(suite="unit", seed=0), JOINT_NAMES_27, 0.02,
                         cfg=make_mcap_log_cfg(log_tf=False))


def _steps(writer: RolloutWriter, model, count: int = 3) -> None:
    home = model.key("home").qpos
    for k in range(count):
        writer.log_step(0.02 * k, home, np.zeros(model.nv), home[7:], COMMAND)


def test_the_target_is_replaced_only_when_the_rollout_is_finished(tmp_path, model) -> None:
    """While recording, the old file is intact and the new one lives in a hidden file beside it."""
    target = tmp_path / "run.mcap"
    target.write_bytes(OLD)
    writer = _writer(model, target)
    _steps(writer, model)
    assert target.read_bytes() == OLD and writer.temporary_path.parent == tmp_path
    assert writer.temporary_path.name.startswith(".run.mcap.") and writer.temporary_path.is_file()
    assert writer.close(summary={"steps": 3}) == target
    assert list(tmp_path.iterdir()) == [target]
    rollout = read_rollout(target)
    assert rollout.complete and len(rollout.time_s) == 3 and "summary" in rollout.records


@pytest.mark.parametrize("error", [RuntimeError("simulator blew up"), KeyboardInterrupt()])
def test_a_failed_or_interrupted_rollout_leaves_the_old_file_and_no_temporary(tmp_path, model, error) -> None:
    target = tmp_path / "run.mcap"
    target.write_bytes(OLD)
    with pytest.raises(type(error)):
        with _writer(model, target) as writer:
            _steps(writer, model)
            raise error
    assert target.read_bytes() == OLD and list(tmp_path.iterdir()) == [target]
    fresh = tmp_path / "new.mcap"
    writer = _writer(model, fresh)
    writer.abort()
    assert not fresh.exists() and list(tmp_path.iterdir()) == [target]


def test_an_interrupted_plan_run_keeps_the_old_recording(tmp_path, monkeypatch) -> None:
    """lwbc run stopped mid-plan (Ctrl-C): the earlier plan.mcap is unchanged, nothing else is left."""
    from test_mcap import random_student

    from lwbc.eval.plan import parse_plan
    from lwbc.eval.rollout import run_plan
    from lwbc.policies.loading import load_policy

    policy = load_policy(random_student(tmp_path / "s.pt"))
    act, calls = policy.act, []

    def interrupted(obs):
        calls.append(1)
        if len(calls) == 10:
            raise KeyboardInterrupt
        return act(obs)

    monkeypatch.setattr(policy, "act", interrupted)
    target = tmp_path / "plan.mcap"
    target.write_bytes(OLD)
    with pytest.raises(KeyboardInterrupt):
        run_plan(policy, parse_plan("walk forward: 1\n"), target, fidelity=False)
    assert target.read_bytes() == OLD and sorted(p.name for p in tmp_path.iterdir()) == ["plan.mcap", "s.pt"]


def test_recordings_get_the_usual_permissions(tmp_path, model) -> None:
    """The file is readable by others as a plain open() would make it (the umask applies, not 0600)."""
    old = os.umask(0o022)
    try:
        writer = _writer(model, tmp_path / "run.mcap")
        _steps(writer, model, 1)
        path = writer.close()
    finally:
        os.umask(old)
    assert path.stat().st_mode & 0o777 == 0o644


def test_a_folder_that_cannot_be_created_is_one_error(tmp_path, model) -> None:
    (tmp_path / "file").write_text("x")
    with pytest.raises(LwbcError, match="cannot write the rollout file"):
        _writer(model, tmp_path / "file" / "run.mcap")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]
