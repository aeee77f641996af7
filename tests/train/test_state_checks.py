"""Checks of a run folder and of --init-from made before rsl-rl loads (torch-free)."""

from __future__ import annotations

import pytest
import torch

from lwbc.errors import LwbcError
from lwbc.policies.checkpoint import META_KEY
from lwbc.train.states import POLICY_MARKER, TEACHER_STATE_MARKER, check_run_folder, resolve_init_from


def test_the_markers_are_what_the_writers_write() -> None:
    """The teacher's training-state format string and the policy checkpoint key (a rename must fail here)."""
    import inspect

    from lwbc.train import teacher

    assert POLICY_MARKER.decode() == META_KEY
    assert f'"format": "{TEACHER_STATE_MARKER.decode()}"' in inspect.getsource(teacher.TeacherTrainer)


def test_resume_needs_a_state_and_a_new_run_needs_none(tmp_path) -> None:
    with pytest.raises(LwbcError, match="--resume: .* holds no training state"):
        check_run_folder(tmp_path, resume=True)
    check_run_folder(tmp_path, resume=False)
    (tmp_path / "checkpoints").mkdir()
    (tmp_path / "checkpoints" / "latest.txt").write_text("train_000001.pt\n")
    check_run_folder(tmp_path, resume=True)
    with pytest.raises(LwbcError, match="already holds a run \\(latest train_000001.pt\\)"):
        check_run_folder(tmp_path, resume=False)


def test_init_from_refuses_policy_checkpoints_and_missing_states_only(tmp_path) -> None:
    """A policy checkpoint and a missing file are refused; a training state, and anything that is not
    a torch archive (left to the full check when it loads), pass."""
    state = tmp_path / "train_000010.pt"
    torch.save({"format": "lwbc-teacher-train", "version": 3, "note": "lwbc_meta_json"}, state)
    assert resolve_init_from(state) == state
    policy = tmp_path / "cvae.pt"
    torch.save({META_KEY: "{}", "state_dict": {}}, policy)
    with pytest.raises(LwbcError, match="not a teacher training state \\(a policy checkpoint\\)"):
        resolve_init_from(policy)
    other = tmp_path / "bytes.pt"
    other.write_bytes(b"not an archive")
    assert resolve_init_from(other) == other
    with pytest.raises(LwbcError, match="no such training state"):
        resolve_init_from(tmp_path / "missing.pt")
    with pytest.raises(LwbcError, match="no training state in it"):
        resolve_init_from(tmp_path)
    (tmp_path / "checkpoints").mkdir()
    (tmp_path / "checkpoints" / "latest.txt").write_text(state.name)
    (tmp_path / "checkpoints" / state.name).write_bytes(state.read_bytes())
    assert resolve_init_from(tmp_path) == tmp_path / "checkpoints" / state.name
