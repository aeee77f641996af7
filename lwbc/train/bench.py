"""``lwbc bench train``: how much of a PPO iteration is spent outside the simulator.

Three rates on the same worlds and threads, in world control steps per second:
- ``train_env_steps_per_s``: full teacher PPO iterations (policy inference, task step with
  rewards and observations, PPO update with symmetry augmentation);
- ``task_only_steps_per_s``: the task alone (simulator + reference, rewards, observations) driven
  by random actions;
- ``env_only_steps_per_s``: the simulator alone holding the same targets.
``ratio = train / env_only`` is the fraction of time the simulator gets. ``--teacher-preset``
picks the teacher configuration (``tracker`` by default: 256 worlds x 8 steps, 3 x 4 updates).
"""

from __future__ import annotations

import sys
import tempfile
import time
from contextlib import redirect_stdout

import numpy as np

from lwbc.errors import LwbcError


def bench_train(envs: int | None = None, iterations: int = 5, seed: int = 0, preset: str = "tracker") -> dict:
    """Measure the three rates for a teacher preset (its default world count unless ``envs``);
    returns the JSON-ready result."""
    from lwbc.train.run import resolve_motions
    from lwbc.train.teacher import TeacherTrainer, make_teacher_train_cfg

    if (envs is not None and envs < 1) or iterations < 1:
        raise LwbcError(f"bench train needs --envs >= 1 and --iterations >= 1, got {envs}, {iterations}")
    clips, motions_id = resolve_motions("builtin")
    cfg = make_teacher_train_cfg(num_envs=envs or (256 if preset == "tracker" else 64), seed=seed, preset=preset)
    envs = cfg.task.num_envs
    with tempfile.TemporaryDirectory() as out, redirect_stdout(sys.stderr):
        trainer = TeacherTrainer(cfg, clips, out, motions_id)
        try:
            trainer.train(1, progress=False)  # warm-up: first update, TensorBoard writer
            start = time.perf_counter()
            trainer.train(1 + iterations, progress=False)
            train_s = time.perf_counter() - start
            steps = iterations * cfg.num_steps_per_env
            row = trainer.history[-1]
            update_share = float(np.mean([h["learn_s"] / (h["learn_s"] + h["collect_s"])
                                          for h in trainer.history[1:]]))

            task = trainer.task
            rng = np.random.default_rng(seed)
            actions = rng.normal(scale=cfg.init_noise_std, size=(steps, envs, task.num_actions))
            start = time.perf_counter()
            for k in range(steps):
                task.step(actions[k])
            task_s = time.perf_counter() - start

            sim = task.sim
            targets = sim.last_targets.copy()
            start = time.perf_counter()
            for _ in range(steps):
                sim.step(targets)
            env_s = time.perf_counter() - start
        finally:
            trainer.close()
    world_steps = steps * envs
    return {
        "preset": preset, "envs": envs, "iterations": iterations,
        "steps_per_env_per_iteration": cfg.num_steps_per_env,
        "train_env_steps_per_s": round(world_steps / train_s, 1),
        "task_only_steps_per_s": round(world_steps / task_s, 1),
        "env_only_steps_per_s": round(world_steps / env_s, 1),
        "ratio": round(env_s / train_s, 4),
        "update_time_share": round(update_share, 4),
        "symmetry_augmentation": cfg.symmetry_augmentation,
        "last_iteration_steps_per_s": round(row["steps_per_s"], 1),
    }
