"""``lwbc bench env`` and ``lwbc demo``: throughput of the batched simulator.

The benchmark compares, on the same models and thread count, (a) lwbc's full control step
(physics, state arrays, proprio and teacher observations, history buffer, and resets of worlds
that fell) with (b) the bare stepping machinery for the same substeps (the rollout call and
the state hand-over, nothing else), plus the 1- and 2-thread figures and an alternative
stepping schemes (a ``concurrent.futures`` pool calling ``mj_step(m, d, nstep)`` per world, and
``mujoco.batch.Batch``).
All measurements run interleaved in short blocks, so background load affects them alike.
Rates are in control steps of one world per second (one control step = ``substeps`` physics
steps), so ``ratio = env_steps_per_s / physics_steps_per_s``.
"""

from __future__ import annotations

import concurrent.futures
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np

from lwbc.errors import LwbcError
from lwbc.sim.batch import FULL_STATE, BatchedSim, available_cores, make_sim_cfg
from lwbc.sim.layout import STUDENT_HISTORY_RATE_HZ, STUDENT_HISTORY_STEPS
from lwbc.sim.observations import HistoryBuffer
from lwbc.sim.randomization import make_randomization_cfg

log = logging.getLogger(__name__)

FALLEN_HEIGHT_M = 0.3
"""Pelvis height below which the benchmark and demo count a world as fallen and reset it."""

BLOCK_S = 0.25
"""Length of one interleaved measurement block."""


@dataclass
class Runner:
    """One measured configuration: ``run(k)`` performs k control steps of all its worlds."""

    name: str
    num_envs: int
    run: Callable[[int], None]
    steps: int = 0
    elapsed_s: float = 0.0
    block_steps: int = 1

    @property
    def rate(self) -> float:
        """World control steps per second so far."""
        return self.steps * self.num_envs / self.elapsed_s if self.elapsed_s > 0 else 0.0


class StateRecorder:
    """A sample of the (state, control) pairs the full control step started from, kept so that
    the raw physics measurement steps the same physical situations (standing, falling, lying
    robots cost different solver work), not a copy that drifts elsewhere. Only every
    ``stride``-th step is copied, so the recording barely weighs on the measured control step."""

    def __init__(self, capacity: int = 64, stride: int = 8) -> None:
        self.capacity = capacity
        self.stride = stride
        self.states: list[np.ndarray] = []
        self.controls: list[np.ndarray] = []
        self._next = 0
        self._calls = 0

    def record(self, state: np.ndarray, control: np.ndarray) -> None:
        """Keep a copy of every ``stride``-th call (a ring buffer of ``capacity`` entries)."""
        self._calls += 1
        if (self._calls - 1) % self.stride:
            return
        if len(self.states) < self.capacity:
            self.states.append(state.copy())
            self.controls.append(control.copy())
        else:
            self.states[self._next][:] = state
            self.controls[self._next][:] = control
            self._next = (self._next + 1) % self.capacity


def env_runner(sim: BatchedSim, name: str, recorder: StateRecorder | None = None) -> Runner:
    """Full control step: step, observations, history, reset of fallen worlds."""
    targets = np.tile(sim.home_joint_pos, (sim.num_envs, 1))
    history = HistoryBuffer(STUDENT_HISTORY_STEPS, sim.proprio_obs().shape[1],
                            int(round(1.0 / (sim.dt_s * STUDENT_HISTORY_RATE_HZ))))
    history.push(sim.proprio_obs())

    def run(k: int) -> None:
        for _ in range(k):
            if recorder is not None:
                recorder.record(sim.state, sim.rollout_control)
            info = sim.step(targets)
            fallen = np.flatnonzero(sim.base_pos_w[:, 2] < FALLEN_HEIGHT_M)
            if len(fallen):
                sim.reset(fallen)
            obs = sim.proprio_obs()
            sim.teacher_state()
            reset = np.union1d(fallen, np.flatnonzero(info.failed))
            if len(reset):  # their next sample fills the whole history
                history.reset(reset)
            history.push(obs)
    return Runner(name, sim.num_envs, run)


def physics_runner(sim: BatchedSim, name: str, recorder: StateRecorder) -> Runner:
    """Bare stepping machinery of ``sim``, replaying the states the env runner started from."""
    stepper = sim.stepper
    cursor = [0]

    def run(k: int) -> None:
        count = len(recorder.states)
        for _ in range(k):
            i = cursor[0] % count
            stepper.advance(recorder.states[i], recorder.controls[i])
            cursor[0] += 1
    return Runner(name, sim.num_envs, run)


def threadpool_runner(sim: BatchedSim, pool: concurrent.futures.ThreadPoolExecutor, threads: int,
                      name: str) -> Runner:
    """The alternative: one ``MjData`` per world, ``mj_step(nstep)`` per world on a Python pool."""
    n, models = sim.num_envs, sim.models
    datas = [mujoco.MjData(m) for m in models]
    out = np.zeros_like(sim.state)
    sens = np.zeros_like(sim.sensordata)
    ctrl = sim.rollout_control[:, 0, :sim.num_actions].copy()
    chunks = [range(c * n // threads, (c + 1) * n // threads) for c in range(threads)]

    def work(rows: range) -> None:
        for i in rows:
            d = datas[i]
            d.ctrl[:] = ctrl[i]
            mujoco.mj_step(models[i], d, nstep=sim.substeps)  # releases the GIL
            mujoco.mj_getState(models[i], d, out[i], FULL_STATE)
            sens[i] = d.sensordata

    def run(k: int) -> None:
        for i, d in enumerate(datas):
            mujoco.mj_setState(models[i], d, sim.state[i], FULL_STATE)
        for _ in range(k):
            list(pool.map(work, chunks))
    return Runner(name, n, run)


def batch_runner(sim: BatchedSim, threads: int, name: str) -> Runner:
    """The other alternative: ``mujoco.batch.Batch`` (state rows with warm start, per-world models)."""
    from mujoco.batch import Batch

    batch = Batch(sim.base_model, sim.num_envs, nthread=threads)
    batch.set_models(sim.models)
    batch.bind("sensordata")  # copied out after every call, as the simulator needs
    ctrl = sim.rollout_control[:, 0, :sim.num_actions].copy()

    def run(k: int) -> None:
        batch.qpos[:] = sim.qpos
        batch.qvel[:] = sim.qvel
        batch.ctrl[:] = ctrl
        for _ in range(k):
            batch.step(nstep=sim.substeps)
    return Runner(name, sim.num_envs, run)


def measure(runners: list[Runner], seconds: float) -> None:
    """Run the runners round-robin in ~``BLOCK_S`` blocks until each has run ``seconds``."""
    for r in runners:  # warm up and size the blocks
        start = time.perf_counter()
        r.run(2)
        per_step = max((time.perf_counter() - start) / 2, 1e-6)
        r.block_steps = max(1, int(BLOCK_S / per_step))
    while any(r.elapsed_s < seconds for r in runners):
        for r in runners:
            if r.elapsed_s >= seconds:
                continue
            start = time.perf_counter()
            r.run(r.block_steps)
            r.elapsed_s += time.perf_counter() - start
            r.steps += r.block_steps


def bench_env(envs: int, seconds: float, threads: int = 0, seed: int = 0) -> dict:
    """Measure the full control step against bare physics; return the JSON-ready results."""
    if envs < 1 or seconds <= 0 or threads < 0:
        raise LwbcError(f"bench env needs --envs >= 1, --seconds > 0, --threads >= 0; "
                        f"got {envs}, {seconds}, {threads}")
    rand = make_randomization_cfg()
    sims = {t: BatchedSim(make_sim_cfg(envs, seed=seed, threads=t, randomization=rand))
            for t in sorted({threads or available_cores(), 1, 2})}
    sim = sims[threads or available_cores()]
    used = sim.cfg.num_threads
    pool = concurrent.futures.ThreadPoolExecutor(max_workers=used)
    try:
        recorders = {t: StateRecorder() for t in sims}
        env = env_runner(sim, "env", recorders[used])
        runners = [env, physics_runner(sim, "physics", recorders[used]),
                   threadpool_runner(sim, pool, used, "threadpool"), batch_runner(sim, used, "batch")]
        env1 = env_runner(sims[1], "env_1thread", recorders[1]) if used != 1 else env
        env2 = env_runner(sims[2], "env_2threads", recorders[2]) if used != 2 else env
        runners += [r for r in (env1, env2) if r is not env]
        phys1 = physics_runner(sims[1], "physics_1thread", recorders[1]) if used != 1 else runners[1]
        if phys1 is not runners[1]:
            runners.append(phys1)
        log.info(f"measuring {len(runners)} configurations for {seconds:g} s each ...")
        measure(runners, seconds)
    finally:
        pool.shutdown()
        for s in sims.values():
            s.close()
    physics = runners[1]
    return {
        "envs": envs,
        "threads": used,
        "substeps": sim.substeps,
        "backend": "mujoco.rollout",
        "env_steps_per_s": round(env.rate, 1),
        "physics_steps_per_s": round(physics.rate, 1),
        "ratio": round(env.rate / physics.rate, 4),
        "physics_substeps_per_s": round(physics.rate * sim.substeps, 1),
        "realtime_factor": round(env.rate * sim.dt_s, 2),
        "env_steps_per_s_1thread": round(env1.rate, 1),
        "physics_steps_per_s_1thread": round(phys1.rate, 1),
        "env_steps_per_s_2threads": round(env2.rate, 1),
        "scaling_2threads": round(env2.rate / env1.rate, 4),
        "threadpool_physics_steps_per_s": round(runners[2].rate, 1),
        "batch_physics_steps_per_s": round(runners[3].rate, 1),
        "failures": int(sim.failures_total),
        "seconds_per_measurement": seconds,
    }


def demo_cfg(envs: int, seconds: float):
    """The randomised worlds of ``lwbc demo`` (checked arguments)."""
    if envs < 1 or seconds <= 0:
        raise LwbcError(f"demo needs --envs >= 1 and --seconds > 0, got {envs}, {seconds}")
    return make_sim_cfg(envs, seed=0, randomization=make_randomization_cfg())


def run_demo(cfg, seconds: float = 5.0) -> dict:
    """Hold the home pose in the worlds of ``cfg`` for ``seconds`` of wall time, resetting worlds
    that fall; returns the step count, wall time, throughput and what happened to the worlds."""
    envs = cfg.num_envs
    with BatchedSim(cfg) as sim:
        targets = np.tile(sim.home_joint_pos, (envs, 1))
        steps = falls = pushes = 0
        heights: list[float] = []
        start = time.perf_counter()
        while time.perf_counter() - start < seconds:
            info = sim.step(targets)
            pushes += int(info.pushed.sum())
            fallen = np.flatnonzero(sim.base_pos_w[:, 2] < FALLEN_HEIGHT_M)
            falls += len(fallen)
            if len(fallen):
                sim.reset(fallen)
            heights.append(float(np.mean(sim.base_pos_w[:, 2])))
            steps += 1
        wall = time.perf_counter() - start
        return {"envs": envs, "steps": steps, "dt_s": sim.dt_s, "wall_s": wall, "env_steps_per_s": steps * envs / wall,
                "mean_base_height_m": float(np.mean(heights)), "falls": falls, "pushes": pushes,
                "sim_failures": int(sim.failures_total)}


__all__ = ["FALLEN_HEIGHT_M", "Runner", "batch_runner", "bench_env", "demo_cfg", "env_runner", "measure",
           "physics_runner", "run_demo", "threadpool_runner"]
