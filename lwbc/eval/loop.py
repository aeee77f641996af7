"""The evaluation stage's one control loop: what a control step is, for every rollout it runs.

The suites' episodes (:func:`lwbc.eval.runner.run_batch`, and through it the latent collection of
``lwbc tsne``), the paper experiments (:func:`lwbc.eval.drive.rollout`) and ``lwbc run``
(:func:`lwbc.eval.rollout.run_plan`) all step through :func:`control_steps`. Every control step
``t`` does, in this order:

1. note the simulator's per-world failure counts;
2. ``before(t)``: read what has to be seen before the step (the state a recording logs with it);
3. ``controller(t)``: the PD targets to apply and the latent behind them (None without one);
4. apply the targets for one control step (``stepped.step``);
5. yield the step (:class:`ControlStep`, with the worlds whose simulator failed during it): the
   caller records and judges it in the body of its ``for`` loop before the next step is taken,
   and stops the rollout early by leaving that loop (the suites do once every episode has ended).

What is stepped is anything with ``step(targets)`` and per-world ``failures`` counts
(:class:`Stepped`): a :class:`~lwbc.sim.batch.BatchedSim` itself (``lwbc run``: one free world
following text, with no clip to track, so no task) or a tracking task behind :class:`TaskStepper`.
A simulator failure is read as a rise of its world's count rather than from the step's return
value because a task step does not return the simulator's flags; the two agree (the simulator
counts every failure it flags). The loop draws no random numbers and reads no state beyond those
counts: what a rollout produces depends on its controller, its hooks and the simulator alone.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np

if TYPE_CHECKING:
    from lwbc.tasks.tracking import TrackingTask


class Stepped(Protocol):
    """What :func:`control_steps` steps: N worlds that take (N, J) PD targets one control step at a time."""

    @property
    def failures(self) -> np.ndarray:
        """(N,) simulator failures per world so far."""

    def step(self, targets_rad: np.ndarray) -> object:
        """Hold ``targets_rad`` for one control step (the return value is not read)."""


LoopController = Callable[[int], tuple[np.ndarray, "np.ndarray | None"]]
"""``controller(t) -> (targets (N, J), latent (N, Z) or None)`` for control step ``t``."""


class TaskStepper:
    """A :class:`~lwbc.tasks.tracking.TrackingTask` as a :class:`Stepped` object.

    A step is the task's absolute-target step, then ``after(task)`` (an evaluation policy's
    ``after_step``: kinematic playback and the stand put the state where they want it) before
    anything is measured. The task's own ``terminated`` flags are deliberately not read:
    evaluation judges episodes by its own rule (:mod:`lwbc.eval.episode`).
    """

    def __init__(self, task: TrackingTask, after: Callable[[TrackingTask], None] | None = None) -> None:
        self.task = task
        self.after = after

    @property
    def failures(self) -> np.ndarray:
        """(N,) simulator failures per world so far."""
        return self.task.sim.failures

    def step(self, targets_rad: np.ndarray) -> None:
        """Apply the targets through the task, then the ``after`` hook."""
        self.task.step_targets(targets_rad)
        if self.after is not None:
            self.after(self.task)


@dataclass(frozen=True)
class ControlStep:
    """One applied control step, as :func:`control_steps` yields it."""

    t: int
    """Index of the step (0-based)."""
    targets: np.ndarray
    """The controller's targets, as it returned them (the simulator keeps what it applied in ``last_targets``)."""
    latent: np.ndarray | None
    """The latent behind the targets, as the controller returned it."""
    sim_failed: np.ndarray
    """(N,) bool: the world's simulator failed during the step (and put it back at home)."""


def control_steps(stepped: Stepped, controller: LoopController, steps: int,
                  before: Callable[[int], None] | None = None) -> Iterator[ControlStep]:
    """Step ``stepped`` ``steps`` control steps with ``controller``; yield each step once applied.

    See the module docstring for the order within a step. A caller that leaves its ``for`` loop
    early (every episode of its batch ended) ends the rollout there: no further step is taken.
    """
    for t in range(steps):
        failures = stepped.failures.copy()
        if before is not None:
            before(t)
        targets, latent = controller(t)
        stepped.step(targets)
        yield ControlStep(t, targets, latent, stepped.failures != failures)


__all__ = ["Stepped", "LoopController", "TaskStepper", "ControlStep", "control_steps"]
