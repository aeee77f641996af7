"""``lwbc run`` progress: a line per command and a heartbeat on long commands, never more than one a second."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from lwbc.eval.plan import PlanProgress, parse_plan

DT_S = 0.02


class FakeClock:
    """Wall time that advances by ``step_s`` every time the progress reads it (once per control step)."""

    def __init__(self, step_s: float) -> None:
        self.now, self.step_s = 0.0, step_s

    def __call__(self) -> float:
        value = self.now
        self.now += self.step_s
        return value


def _lines(plan_text: str, wall_per_step_s: float) -> list[str]:
    plan = parse_plan(plan_text, "plan.txt")
    stream = io.StringIO()
    progress = PlanProgress(plan, stream=stream, clock=FakeClock(wall_per_step_s))
    times = np.arange(int(round(plan.duration_s / DT_S))) * DT_S
    for t, ci in zip(times, plan.command_index_at(times + 0.5 * DT_S)):
        progress.update(float(t), int(ci))
    return stream.getvalue().splitlines()


def test_a_slow_run_prints_each_command_and_a_heartbeat_every_ten_seconds() -> None:
    """5x slower than real time: a line when each command starts, then one per 10 s of wall time
    (2 simulated s) during the 10 s command."""
    lines = _lines("walk: 1\nwave: 1\nstand still: 10\n", wall_per_step_s=0.1)
    heads = [line.split(":")[0] for line in lines]
    assert heads == ["run 0.0/12.0 s", "run 1.0/12.0 s", "run 2.0/12.0 s", "run 4.0/12.0 s", "run 6.0/12.0 s",
                     "run 8.0/12.0 s", "run 10.0/12.0 s"]
    assert lines[0] == "run 0.0/12.0 s: command 1/3 'walk'"
    assert "command 2/3 'wave'" in lines[1] and "command 3/3 'stand still'" in lines[2]
    assert lines[3].endswith(", 0.20 simulated s per s")


def test_a_fast_run_of_many_short_commands_does_not_flood() -> None:
    """200 commands of 0.1 s simulated at 20x real time: at most one line per wall second."""
    lines = _lines("".join(f"command {i}: 0.1\n" for i in range(200)), wall_per_step_s=0.001)
    wall_s = 200 * 0.1 / DT_S * 0.001  # 1 s of wall time per 1000 steps
    assert 1 <= len(lines) <= wall_s + 1 and lines[0].startswith("run 0.0/20.0 s: command 1/200")


def test_long_command_texts_are_shortened() -> None:
    lines = _lines(f"{'x' * 300}: 0.1\n", wall_per_step_s=0.1)
    assert len(lines) == 1 and len(lines[0]) < 120 and "..." in lines[0]


def test_run_plan_reports_progress(tmp_path: Path) -> None:
    """A real plan run calls the progress with the simulated time and the active command."""
    from test_mcap import PLAN, random_student

    from lwbc.eval.rollout import run_plan
    from lwbc.policies.loading import load_policy

    stream = io.StringIO()
    plan = parse_plan(PLAN, "plan.txt")
    progress = PlanProgress(plan, stream=stream, min_interval_s=0.0)
    run_plan(load_policy(random_student(tmp_path / "s.pt")), plan, None, fidelity=False, progress=progress)
    lines = stream.getvalue().splitlines()
    assert lines[0] == "run 0.0/1.0 s: command 1/2 'walk forward'"
    assert any(line.startswith("run 0.5/1.0 s: command 2/2 'wave the right hand'") for line in lines)
