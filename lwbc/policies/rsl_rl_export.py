"""A teacher checkpoint in rsl-rl's layout: the file ``OnPolicyRunner.save`` writes and ``.load`` reads.

``lwbc export --policy teacher --rsl-rl OUT.pt`` builds rsl-rl's own PPO (actor and critic
``MLPModel`` over one ``policy`` observation group, ``[teacher_state | reference]``, the Adam
optimiser) through an ``OnPolicyRunner`` on a one-world stand-in environment of the teacher's
observation and action sizes, loads the teacher's actor weights into rsl-rl's actor and saves
with ``OnPolicyRunner.save``. So the file holds ``actor_state_dict``, ``critic_state_dict``,
``optimizer_state_dict``, ``iter`` and ``infos``, exactly as rsl-rl writes them.

What an lwbc checkpoint does not hold is not invented: the critic and the optimiser moments are
rsl-rl's fresh initialisation (seed 0) and the action-noise std is the training's initial std
(``init_noise_std``); ``infos`` says so and carries the lwbc metadata. The actor, the part a
deployment or a fine-tuning run starts from, is the trained one: its mean action equals the lwbc
teacher's raw action (checked before writing).
"""

from __future__ import annotations

import contextlib
import io
import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch

from lwbc.errors import LwbcError

NOTE = ("actor trained; critic and optimiser freshly initialised by rsl-rl (seed 0) and action-noise std "
        "at the training's initial value: an lwbc checkpoint holds the actor only")


class _ShapeEnv:
    """The smallest rsl-rl ``VecEnv`` that lets ``OnPolicyRunner`` build its models: one world, fixed sizes."""

    def __init__(self, obs_dim: int, num_actions: int) -> None:
        self.num_envs, self.num_actions, self.device, self.cfg = 1, num_actions, "cpu", {}
        self.max_episode_length = 1
        self.episode_length_buf = torch.zeros(1, dtype=torch.long)
        self._obs_dim = obs_dim

    def get_observations(self) -> Any:
        """One zero observation in the ``policy`` group."""
        from tensordict import TensorDict

        return TensorDict({"policy": torch.zeros(1, self._obs_dim)}, batch_size=[1])

    def step(self, actions: torch.Tensor) -> tuple[Any, torch.Tensor, torch.Tensor, dict]:
        """Never stepped: the runner is only built, filled and saved."""
        raise LwbcError("the export stand-in environment cannot be stepped")


def runner_config(meta: Mapping[str, Any]) -> dict[str, Any]:
    """The rsl-rl runner configuration of a teacher checkpoint (its architecture and PPO settings)."""
    arch, train = meta["arch"], dict(meta.get("train_config") or {})
    model = {"class_name": "rsl_rl.models:MLPModel", "hidden_dims": list(arch["hidden"]),
             "activation": arch.get("activation", "elu"), "obs_normalization": bool(arch.get("normalize_obs", True))}
    std_range = list(train.get("std_range", (1e-6, 1e6)))
    return {
        "num_steps_per_env": int(train.get("num_steps_per_env", 24)), "save_interval": 50,
        "obs_groups": {"actor": ["policy"], "critic": ["policy"]},
        "algorithm": {"class_name": "rsl_rl.algorithms:PPO", "learning_rate": float(train.get("learning_rate", 1e-3)),
                      "num_learning_epochs": int(train.get("num_learning_epochs", 5)),
                      "num_mini_batches": int(train.get("num_mini_batches", 4)),
                      "entropy_coef": float(train.get("entropy_coef", 0.005)), "gamma": float(train.get("gamma", 0.99)),
                      "lam": float(train.get("lam", 0.95)), "desired_kl": float(train.get("desired_kl", 0.01)),
                      "schedule": str(train.get("schedule", "adaptive")), "max_grad_norm": 1.0},
        "actor": {**model, "distribution_cfg": {"class_name": "rsl_rl.modules:GaussianDistribution",
                                                "init_std": float(train.get("init_noise_std", 1.0)),
                                                "std_range": std_range}},
        "critic": dict(model),
        "logger": "tensorboard",
    }


def make_runner(meta: Mapping[str, Any]) -> Any:
    """An ``OnPolicyRunner`` with the teacher's architecture on the stand-in environment (seed 0)."""
    from rsl_rl.runners import OnPolicyRunner

    arch = meta["arch"]
    env = _ShapeEnv(int(arch["state_dim"]) + int(arch["reference_dim"]), int(arch["num_actions"]))
    torch.manual_seed(0)
    with contextlib.redirect_stdout(io.StringIO()):  # rsl-rl prints the models
        return OnPolicyRunner(env, runner_config(meta), log_dir=None, device="cpu")  # type: ignore[arg-type]


def actor_mean(runner: Any, obs: torch.Tensor) -> torch.Tensor:
    """rsl-rl's deterministic (mean) action of the runner's actor."""
    from tensordict import TensorDict

    policy = runner.get_inference_policy()
    with torch.inference_mode():
        return policy(TensorDict({"policy": obs}, batch_size=[obs.shape[0]]))


def export_rsl_rl(meta: Mapping[str, Any], state: Mapping[str, torch.Tensor], out: Path) -> dict[str, Any]:
    """Write a teacher checkpoint in rsl-rl's layout to ``out`` (see the module docstring)."""
    if meta.get("kind") != "teacher":
        raise LwbcError(f"{meta.get('source', 'checkpoint')}: --rsl-rl exports a PPO teacher; this is a "
                        f"{meta.get('kind')} student (distilled, not an rsl-rl actor-critic)")
    runner = make_runner(meta)
    actor = runner.alg.actor
    missing, unexpected = actor.load_state_dict(dict(state), strict=False)
    if unexpected or any(not k.startswith("distribution") for k in missing):
        raise LwbcError(f"{meta.get('source')}: actor weights do not fit rsl-rl's MLPModel (unexpected "
                        f"{list(unexpected)}, missing {[k for k in missing if not k.startswith('distribution')]})")
    from lwbc.policies.loading import build_module
    from lwbc.policies.teacher import split_teacher_obs

    module = build_module(meta, state)
    obs = torch.randn(8, module.cfg.obs_dim, generator=torch.Generator().manual_seed(0))
    with torch.inference_mode():
        expected = module(**split_teacher_obs(obs, module.cfg.state_dim))
    diff = float((actor_mean(runner, obs) - expected).abs().max())
    if not diff <= 1e-6:
        raise LwbcError(f"{out}: rsl-rl's actor differs from the lwbc teacher by {diff:.3g}; not written")
    infos = {"lwbc_meta": json.dumps({k: v for k, v in meta.items() if k != "source"}, sort_keys=True),
             "lwbc_source": str(meta.get("source", "")), "note": NOTE,
             "observation": "policy = [teacher_state | reference]", "runner_cfg": json.dumps(runner_config(meta))}
    runner.current_learning_iteration = int((meta.get("train_config") or {}).get("iteration", 0))
    try:
        runner.save(str(out), infos=infos)
    except OSError as err:
        raise LwbcError(f"{out}: cannot write the rsl-rl checkpoint ({err.strerror or err})") from err
    keys = sorted(torch.load(out, weights_only=False, map_location="cpu"))
    return {"rsl_rl": str(out), "keys": keys, "iter": runner.current_learning_iteration, "max_abs_diff": diff,
            "note": NOTE}


__all__ = ["NOTE", "runner_config", "make_runner", "actor_mean", "export_rsl_rl"]
