"""The evaluation stage's control loop: per-step order, failure flags and stopping early."""

from __future__ import annotations

import numpy as np

from lwbc.eval.loop import ControlStep, control_steps


class _Worlds:
    """Two fake worlds that log every call and fail world 1 on the step given."""

    def __init__(self, calls: list[str], fail_at: int) -> None:
        self.calls, self.fail_at, self.steps = calls, fail_at, 0
        self.failures = np.zeros(2, dtype=np.int64)

    def step(self, targets_rad: np.ndarray) -> None:
        self.calls.append(f"step {self.steps}")
        if self.steps == self.fail_at:
            self.failures[1] += 2  # two failures in one step (before and after the physics) read as one
        self.steps += 1


def test_each_step_reads_then_controls_then_steps_then_reports() -> None:
    calls: list[str] = []
    worlds = _Worlds(calls, fail_at=1)

    def control(t: int) -> tuple[np.ndarray, np.ndarray | None]:
        calls.append(f"control {t}")
        return np.full((2, 3), float(t)), None

    seen: list[ControlStep] = []
    for step in control_steps(worlds, control, 3, before=lambda t: calls.append(f"before {t}")):
        calls.append(f"report {step.t}")
        seen.append(step)
    assert calls == [f"{what} {t}" for t in range(3) for what in ("before", "control", "step", "report")]
    assert [s.sim_failed.tolist() for s in seen] == [[False, False], [False, True], [False, False]]
    assert seen[2].targets[0, 0] == 2.0 and seen[2].latent is None


def test_leaving_the_loop_takes_no_further_step() -> None:
    calls: list[str] = []
    worlds = _Worlds(calls, fail_at=-1)
    for step in control_steps(worlds, lambda t: (np.zeros((2, 3)), np.ones((2, 4))), 10):
        if step.t == 1:
            break
    assert worlds.steps == 2
