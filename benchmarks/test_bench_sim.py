"""pytest-benchmark timings of the batched simulator (run with ``--benchmark-enable``)."""

from __future__ import annotations

import numpy as np
import pytest

from lwbc.sim.batch import BatchedSim, make_sim_cfg
from lwbc.sim.observations import HistoryBuffer
from lwbc.sim.randomization import make_randomization_cfg

N = 16


@pytest.fixture(scope="module")
def sim() -> BatchedSim:
    s = BatchedSim(make_sim_cfg(N, seed=0, threads=0, randomization=make_randomization_cfg(disable=("push",))))
    yield s
    s.close()


def test_bench_control_step(benchmark, sim: BatchedSim) -> None:
    """One control step of 16 worlds: 4 physics substeps, failure checks, state arrays."""
    targets = np.tile(sim.home_joint_pos, (N, 1))
    benchmark(sim.step, targets)
    assert np.isfinite(sim.state).all()


def test_bench_physics_only(benchmark, sim: BatchedSim) -> None:
    """The bare rollout call for the same worlds and substeps, for comparison with the step."""
    state = sim.state.copy()
    benchmark(sim.stepper.advance, state, sim.rollout_control)


def test_bench_proprio_obs(benchmark, sim: BatchedSim) -> None:
    """Building o_t (N, 90) from the state arrays."""
    assert benchmark(sim.proprio_obs).shape == (N, 90)


def test_bench_teacher_state(benchmark, sim: BatchedSim) -> None:
    """Building s_t (N, 175), frame conversions and privileged block included."""
    def build() -> np.ndarray:
        sim._frames = None  # measure the frame conversions too, as after a fresh step
        return sim.teacher_state()
    assert benchmark(build).shape == (N, 175)


def test_bench_history_append(benchmark) -> None:
    """Appending one control step to the 10 Hz student history and reading it back."""
    hist = HistoryBuffer(steps=20, obs_dim=90, stride=5)
    hist.push(np.zeros((N, 90)))
    obs = np.ones((N, 90))

    def run() -> np.ndarray:
        hist.push(obs)
        return hist.array
    assert benchmark(run).shape == (N, 20, 90)
