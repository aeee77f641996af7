"""Live play (the simulation behind ``lwbc view --policy``): stepping, command changes, reset."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from lwbc.errors import LwbcError
from lwbc.eval.live import LiveStudent
from tests.eval.test_mcap import random_student


def test_a_live_student_moves_follows_new_commands_and_resets(tmp_path: Path, tiny_clips: list) -> None:
    """Steps advance time and move the robot; a new command restarts the ghost from the robot; reset
    puts the robot back at home."""
    live = LiveStudent(str(random_student(tmp_path / "s.pt")), "walk forward", reference_clips=tiny_clips)
    try:
        home = live.robot_qpos()
        assert live.ghost_qpos() is None
        for _ in range(25):
            live.step()
        assert live.time_s == pytest.approx(25 * live.dt_s)
        assert not np.allclose(live.robot_qpos(), home) and live.ghost_qpos() is not None
        live.set_command("wave the right hand")
        live.step()
        status = live.status()
        assert status["command"] == "wave the right hand" and set(status) == {"t", "command", "base height",
                                                                               "pelvis speed"}
        live.reset()
        np.testing.assert_allclose(live.robot_qpos(), home, atol=1e-9)
    finally:
        live.close()


def test_live_play_refuses_a_teacher_and_an_empty_command(tmp_path: Path) -> None:
    """A teacher has no text input; an empty command is not a command: one line each."""
    with pytest.raises(LwbcError, match="give a student"):
        LiveStudent("teacher", "walk")
    with pytest.raises(LwbcError, match="--text must hold a command"):
        LiveStudent(str(random_student(tmp_path / "s.pt")), "  ")
