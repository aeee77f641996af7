"""How :class:`~lwbc.sim.batch.BatchedSim` is built and stepped: its config, the MuJoCo thread-pool
stepper and what one step reports, one-world forward passes after resets, and the snapshot
format of an exact resume.

:class:`RolloutStepper` wraps ``mujoco.rollout.Rollout``: one ``MjModel`` per world (each with its
own randomised parameters), one ``MjData`` per thread, the GIL released, every world's states and
sensor values returned as arrays with a leading world axis. Each call starts from a fully
specified state (``mjSTATE_FULLPHYSICS``, zero solver warm start), so a world's trajectory does
not depend on the thread that ran it.

A snapshot is a dict of arrays plus a JSON string (counters and the bit-generator states), the
two things a ``torch.save``'d training state can hold without pickling numpy objects.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from dataclasses import dataclass, field

import mujoco
import mujoco.rollout
import numpy as np

from lwbc.errors import LwbcError
from lwbc.robot.g1 import G1Cfg, make_g1_cfg
from lwbc.sim.randomization import RandomizationCfg, make_randomization_cfg

FULL_STATE = int(mujoco.mjtState.mjSTATE_FULLPHYSICS)
"""State spec of a world's row in ``BatchedSim.state`` (time, qpos, qvel, act, warm start, ...)."""
CONTROL_SPEC = int(mujoco.mjtState.mjSTATE_CTRL) | int(mujoco.mjtState.mjSTATE_XFRC_APPLIED)
"""Control spec of a substep: actuator controls, then every body's applied wrench."""


def available_cores() -> int:
    """CPU cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


@dataclass(frozen=True)
class SimCfg:
    """How to build and step the batched simulator."""

    num_envs: int
    """Number of independent worlds."""
    seed: int = 0
    """Seed of every random draw (startup, reset and push terms each get their own stream)."""
    threads: int = 0
    """Worker threads; 0 uses every core available to the process."""
    randomization: RandomizationCfg = field(default_factory=lambda: make_randomization_cfg(enabled=False))
    """Domain randomisation (all terms off by default)."""
    g1: G1Cfg = field(default_factory=make_g1_cfg)
    """Robot model; its physics and control rates set the substeps."""

    def __post_init__(self) -> None:
        if not isinstance(self.num_envs, (int, np.integer)) or self.num_envs < 1:
            raise LwbcError(f"num_envs must be a positive integer, got {self.num_envs!r}")
        if not isinstance(self.threads, (int, np.integer)) or self.threads < 0:
            raise LwbcError(f"threads must be >= 0 (0: all cores), got {self.threads!r}")
        if not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise LwbcError(f"seed must be a non-negative integer, got {self.seed!r}")

    @property
    def num_threads(self) -> int:
        """Threads actually used: ``threads`` (or all cores), at most one per world."""
        return max(1, min(self.threads or available_cores(), self.num_envs))


def make_sim_cfg(num_envs: int, seed: int = 0, threads: int = 0,
                 randomization: RandomizationCfg | None = None, num_dof: int = 27,
                 **g1_overrides: object) -> SimCfg:
    """Simulator configuration; ``randomization=None`` switches every randomisation term off."""
    g1 = make_g1_cfg(num_dof, **g1_overrides)
    return SimCfg(num_envs=num_envs, seed=seed, threads=threads, g1=g1,
                  randomization=randomization or make_randomization_cfg(enabled=False))


@dataclass(frozen=True)
class StepInfo:
    """What happened in one control step (arrays have a leading world axis)."""

    failed: np.ndarray
    """(N,) bool: the world failed (non-finite state or MuJoCo warning) and was reset to home."""
    failures_total: int
    """Failures since construction, all worlds."""
    pushed: np.ndarray
    """(N,) bool: the world was pushed at the end of this step."""
    push_delta_vel_w: np.ndarray
    """(N, 3) base velocity change of this step's push (zero where none), world frame."""


class RolloutStepper:
    """Advance N worlds by ``substeps`` physics steps with controls held, on MuJoCo's thread pool."""

    def __init__(self, models: list[mujoco.MjModel], threads: int, substeps: int) -> None:
        self.models = models
        self.threads = threads
        self.substeps = substeps
        # nthread=0 runs on the calling thread (GIL released): no pool thread for 1 worker
        self._pool: mujoco.rollout.Rollout | None = mujoco.rollout.Rollout(nthread=threads if threads > 1 else 0)
        self._datas = [mujoco.MjData(models[0]) for _ in range(threads)]
        n = len(models)
        self.state_out = np.zeros((n, substeps, mujoco.mj_stateSize(models[0], FULL_STATE)))
        """(N, substeps, nstate) state after every substep of the last :meth:`advance`."""
        self.sensor_out = np.zeros((n, substeps, models[0].nsensordata))
        """(N, substeps, nsensordata) sensors of every substep (each at that substep's start state)."""

    def advance(self, state: np.ndarray, control: np.ndarray) -> None:
        """Step from (N, nstate) ``state`` with (N, substeps, ncontrol) ``control`` into the outputs."""
        if self._pool is None:
            raise LwbcError("the simulator was closed; build a new one to keep stepping")
        self._pool.rollout(self.models, self._datas, state, control, control_spec=CONTROL_SPEC,
                           nstep=self.substeps, state=self.state_out, sensordata=self.sensor_out,
                           skip_checks=True)

    def close(self) -> None:
        """Stop the thread pool."""
        if self._pool is not None:
            self._pool.close()
            self._pool = None


def forward_world(model: mujoco.MjModel, data: mujoco.MjData, state: np.ndarray, ctrl: np.ndarray,
                  wrench_body: int, force_w: np.ndarray, torque_w: np.ndarray,
                  feet: np.ndarray | None = None) -> np.ndarray:
    """Sensor values of one world at ``state`` (its row is edited in place when ``feet`` are given).

    With ``feet`` (capsule sole geom ids) the free joint is first lowered until the lowest sole
    point touches z = 0, so a reset pose never starts inside or above the ground.
    """
    mujoco.mj_setState(model, data, state, FULL_STATE)
    if feet is not None:
        mujoco.mj_kinematics(model, data)
        axis_z = np.abs(data.geom_xmat[feet, 8])  # capsule axis is the geom z axis
        lowest = data.geom_xpos[feet, 2] - axis_z * model.geom_size[feet, 1] - model.geom_size[feet, 0]
        state[3] -= float(np.min(lowest))  # qpos[2]: the free joint's height
        mujoco.mj_setState(model, data, state, FULL_STATE)
    data.ctrl[:] = ctrl
    data.xfrc_applied[:] = 0.0
    data.xfrc_applied[wrench_body, :3] = force_w
    data.xfrc_applied[wrench_body, 3:] = torque_w
    mujoco.mj_forward(model, data)
    return data.sensordata.copy()


def pack_snapshot(arrays: Mapping[str, np.ndarray], rngs: Mapping[str, np.random.Generator],
                  failures_total: int, num_envs: int) -> tuple[dict[str, np.ndarray], str]:
    """Copies of the evolving ``arrays`` and JSON with the counters and every generator's state."""
    meta = {"failures_total": int(failures_total), "num_envs": int(num_envs),
            "rng": {term: g.bit_generator.state for term, g in rngs.items()}}
    return {name: np.array(value, copy=True) for name, value in arrays.items()}, json.dumps(meta)


def unpack_snapshot(saved: Mapping[str, np.ndarray], meta_json: str, arrays: Mapping[str, np.ndarray],
                    rngs: Mapping[str, np.random.Generator], num_envs: int) -> int:
    """Write a :func:`pack_snapshot` result into ``arrays`` (in place) and ``rngs``; returns failures_total."""
    meta = json.loads(meta_json)
    if meta.get("num_envs") != num_envs:
        raise LwbcError(f"saved simulator state has {meta.get('num_envs')} worlds, this one {num_envs}")
    for name, target in arrays.items():
        value = np.asarray(saved[name]) if name in saved else None
        if value is None or value.shape != target.shape:
            raise LwbcError(f"saved simulator state: {name!r} missing or not of shape {target.shape}")
        target[...] = value
    for term, g in rngs.items():
        g.bit_generator.state = meta["rng"][term]
    return int(meta["failures_total"])


__all__ = ["FULL_STATE", "CONTROL_SPEC", "available_cores", "SimCfg", "make_sim_cfg", "StepInfo", "RolloutStepper",
           "forward_world", "pack_snapshot", "unpack_snapshot"]
