"""PPO teacher training with rsl-rl's OnPolicyRunner, checkpoints with exact resume.

The runner, PPO, the actor-critic MLPs (512-256-128, ELU, empirical observation normalisation)
and the symmetry extension (data augmentation + mirror loss, ``lambda_sym``) are rsl-rl's. This
module only configures them, drives the iterations (so progress, curriculum and checkpoints are
ours) and saves everything needed to continue a run bit-for-bit: network and optimiser state,
PPO's adaptive learning rate, torch's RNG, and the full task state (simulator states, random
streams, curriculum, episode buffers).

Distributed training: rsl-rl's multi-process mode requires CUDA devices (``cuda:<local_rank>``)
and the NCCL backend, so ``torchrun`` with several CPU processes is not supported; on one CPU
machine the simulator's thread pool already uses every core.
"""

from __future__ import annotations

import json
import os
import sys
import time
from contextlib import redirect_stdout
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
from rsl_rl.runners import OnPolicyRunner

from lwbc.errors import LwbcError
from lwbc.train.states import LATEST_MARKER, latest_state
from lwbc.train.task import TaskCfg, TrackingTask, make_task_cfg
from lwbc.train.vecenv import TrackingVecEnv

TRAIN_STATE_VERSION = 1


@dataclass(frozen=True)
class TeacherTrainCfg:
    """PPO and run settings of the teacher."""

    task: TaskCfg = field(default_factory=make_task_cfg)
    iterations: int = 1000
    num_steps_per_env: int = 24
    save_interval: int = 25
    hidden_dims: tuple[int, ...] = (512, 256, 128)
    init_noise_std: float = 0.5
    learning_rate: float = 1e-3
    num_learning_epochs: int = 3
    num_mini_batches: int = 2
    """3 epochs of 2 mini-batches: on 2 CPU cores the update dominates an iteration, and the shipped
    teacher's second stage learned as fast per iteration as 5 x 4 did, in about 60 % of the time."""
    entropy_coef: float = 0.001
    """Small: at 0.005 the policy's action noise grew again after iteration ~2000 (entropy 17.0 -> 17.9)."""
    gamma: float = 0.99
    lam: float = 0.95
    desired_kl: float = 0.01
    symmetry: bool = True
    lambda_sym: float = 1.0
    """Weight of the mirror loss (the paper's lambda_sym)."""
    symmetry_augmentation: bool = True
    torch_threads: int = 0
    """Threads for PPO's updates; 0 uses every core (the simulator is idle during updates, and
    measured on 2 cores the update is about three quarters of an iteration on one thread)."""


def make_teacher_train_cfg(num_envs: int = 64, seed: int = 0, randomize: bool = True,
                           **overrides: object) -> TeacherTrainCfg:
    """Default teacher configuration for this CPU machine."""
    task = make_task_cfg(num_envs=num_envs, seed=seed, randomize=randomize)
    return TeacherTrainCfg(task=task, **overrides)  # type: ignore[arg-type]


def runner_cfg(cfg: TeacherTrainCfg) -> dict:
    """The rsl-rl runner configuration dict."""
    symmetry = None
    if cfg.symmetry:
        symmetry = {"data_augmentation_func": "lwbc.train.vecenv:mirror_augmentation",
                    "use_data_augmentation": cfg.symmetry_augmentation,
                    "use_mirror_loss": True, "mirror_loss_coeff": cfg.lambda_sym}
    model = {"class_name": "rsl_rl.models:MLPModel", "hidden_dims": list(cfg.hidden_dims),
             "activation": "elu", "obs_normalization": True}
    return {
        "num_steps_per_env": cfg.num_steps_per_env,
        "save_interval": cfg.save_interval,
        "obs_groups": {"actor": ["policy"], "critic": ["policy"]},
        "algorithm": {
            "class_name": "rsl_rl.algorithms:PPO", "learning_rate": cfg.learning_rate,
            "num_learning_epochs": cfg.num_learning_epochs, "num_mini_batches": cfg.num_mini_batches,
            "entropy_coef": cfg.entropy_coef, "gamma": cfg.gamma, "lam": cfg.lam,
            "desired_kl": cfg.desired_kl, "schedule": "adaptive", "max_grad_norm": 1.0,
            "symmetry_cfg": symmetry,
        },
        "actor": {**model, "distribution_cfg": {"class_name": "rsl_rl.modules:GaussianDistribution",
                                                "init_std": cfg.init_noise_std}},
        "critic": dict(model),
        "logger": "tensorboard",
        "check_for_nan": True,
    }


def cfg_to_json(cfg: TeacherTrainCfg) -> dict:
    """JSON-ready view of the configuration (stored in every checkpoint)."""
    d = asdict(cfg)
    d["task"]["randomization"]["terms"] = sorted(d["task"]["randomization"]["terms"])
    return json.loads(json.dumps(d, default=list))


def _learning_config(config: dict) -> dict:
    """The configuration minus what may change on resume without changing the learning:
    the total number of iterations (a run can be extended) and the checkpoint interval."""
    return {k: v for k, v in config.items() if k not in ("iterations", "save_interval")}


class TeacherTrainer:
    """Builds the task, the rsl-rl runner and drives training with checkpoints."""

    keep_states = 3
    """Training states kept on disk (each ~9 MB); older ones are deleted after a save."""

    def __init__(self, cfg: TeacherTrainCfg, clips: list, out_dir: str | Path, motions_id: str) -> None:
        self.cfg = cfg
        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.motions_id = motions_id
        torch.manual_seed(cfg.task.seed)
        from lwbc.sim.batch import available_cores

        torch.set_num_threads(cfg.torch_threads or available_cores())
        self.task = TrackingTask(cfg.task, clips)
        self.env = TrackingVecEnv(self.task)
        with redirect_stdout(sys.stderr):
            self.runner = OnPolicyRunner(self.env, runner_cfg(cfg), log_dir=str(self.out_dir / "tb"), device="cpu")
        self.iteration = 0
        self.history: list[dict] = []
        self.parents: list[dict] = []
        """Runs this one was warm-started from (checkpoint, iteration, configuration), oldest first."""

    # -- checkpoints -------------------------------------------------------------------------
    def checkpoint_path(self, iteration: int) -> Path:
        """Where the training state of an iteration is written."""
        return self.out_dir / "checkpoints" / f"train_{iteration:06d}.pt"

    def save(self) -> Path:
        """Write the full training state (exact resume) and update ``latest``."""
        arrays, task_json = self.task.get_state()
        state = {
            "format": "lwbc-teacher-train", "version": TRAIN_STATE_VERSION,
            "iteration": self.iteration, "alg": self.runner.alg.save(),
            "learning_rate": float(self.runner.alg.learning_rate),
            "torch_rng": torch.get_rng_state(),
            "task_arrays": {k: torch.from_numpy(np.ascontiguousarray(v)) for k, v in arrays.items()},
            "task_json": task_json, "obs": self.env._obs.clone(),
            "config_json": json.dumps(cfg_to_json(self.cfg)), "motions": self.motions_id,
            "history_json": json.dumps(self.history), "parents_json": json.dumps(self.parents),
        }
        path = self.checkpoint_path(self.iteration)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp")
        torch.save(state, tmp)
        os.replace(tmp, path)
        (path.parent / LATEST_MARKER).write_text(path.name + "\n")
        for old in sorted(path.parent.glob("train_*.pt"))[:-self.keep_states]:
            old.unlink()
        return path

    @staticmethod
    def _read_state(path: Path) -> dict:
        try:
            state = torch.load(path, weights_only=True)
        except Exception as error:
            raise LwbcError(f"{path}: not a readable teacher training checkpoint ({error})") from None
        if state.get("format") != "lwbc-teacher-train" or state.get("version") != TRAIN_STATE_VERSION:
            raise LwbcError(f"{path}: training state version {state.get('version')!r}, "
                            f"this lwbc reads version {TRAIN_STATE_VERSION}")
        return state

    def load(self, path: str | Path) -> None:
        """Restore a training state written by :meth:`save` (same configuration)."""
        path = Path(path)
        state = self._read_state(path)
        if _learning_config(json.loads(state["config_json"])) != _learning_config(cfg_to_json(self.cfg)):
            raise LwbcError(f"{path}: was written with a different configuration; resume with the same options")
        self._restore(state, task=True)
        self.parents = json.loads(state.get("parents_json", "[]"))

    def warm_start(self, path: str | Path) -> None:
        """Continue another run's training state under this run's (different) PPO settings.

        Networks, observation normalisers, optimiser and learning rate, iteration count and
        history carry over, and so do the simulator and curriculum when the task configuration is
        the same; the parent's checkpoint, iteration and configuration are recorded in
        ``parents`` (saved with every state and exported with the policy).
        """
        path = Path(path)
        state = self._read_state(path)
        parent_cfg = json.loads(state["config_json"])
        if parent_cfg["hidden_dims"] != list(self.cfg.hidden_dims):
            raise LwbcError(f"{path}: network {parent_cfg['hidden_dims']} differs from this run's "
                            f"{list(self.cfg.hidden_dims)}; a warm start keeps the network")
        same_task = parent_cfg["task"] == cfg_to_json(self.cfg)["task"]
        self._restore(state, task=same_task)
        self.parents = [*json.loads(state.get("parents_json", "[]")),
                        {"checkpoint": str(path), "iteration": int(state["iteration"]), "config": parent_cfg}]

    def _restore(self, state: dict, task: bool) -> None:
        self.runner.alg.load(state["alg"], None, strict=True)
        self.runner.alg.learning_rate = float(state["learning_rate"])
        for group in self.runner.alg.optimizer.param_groups:
            group["lr"] = self.runner.alg.learning_rate
        torch.set_rng_state(state["torch_rng"])
        if task:
            self.task.set_state({k: v.numpy() for k, v in state["task_arrays"].items()}, state["task_json"])
            self.env._obs = state["obs"]
        self.iteration = int(state["iteration"])
        self.history = json.loads(state["history_json"])

    def latest_checkpoint(self) -> Path | None:
        """The newest training state in ``out_dir``, if any."""
        return latest_state(self.out_dir)

    # -- training ----------------------------------------------------------------------------
    def train(self, iterations: int, progress: bool = True) -> list[dict]:
        """Run PPO iterations up to ``iterations`` in total, saving every ``save_interval``."""
        runner, alg = self.runner, self.runner.alg
        alg.train_mode()
        runner.logger.init_logging_writer()
        obs = self.env.get_observations()
        start_iteration, t_start = self.iteration, time.time()
        steps_per_iteration = self.cfg.num_steps_per_env * self.env.num_envs
        while self.iteration < iterations:
            t0 = time.time()
            logs: dict[str, list[float]] = {}
            with torch.inference_mode():
                for _ in range(self.cfg.num_steps_per_env):
                    actions = alg.act(obs)
                    obs, rewards, dones, extras = self.env.step(actions)
                    alg.process_env_step(obs, rewards, dones, extras)
                    for k, v in extras["log"].items():
                        logs.setdefault(k, []).append(float(v))
                alg.compute_returns(obs)
            t_collect = time.time() - t0
            with redirect_stdout(sys.stderr):
                losses = alg.update()
            t_learn = time.time() - t0 - t_collect
            self.iteration += 1
            row = {"iteration": self.iteration, "steps_per_s": steps_per_iteration / (t_collect + t_learn),
                   "collect_s": t_collect, "learn_s": t_learn, **{f"Loss/{k}": float(v) for k, v in losses.items()},
                   **{k.lstrip("/"): float(np.mean(v)) for k, v in logs.items()}}
            self.history.append(row)
            writer = runner.logger.writer
            if writer is not None:
                for k, v in row.items():
                    if k != "iteration":
                        writer.add_scalar(k, v, self.iteration)
            if progress:
                done = self.iteration - start_iteration
                eta_s = (time.time() - t_start) / done * (iterations - self.iteration)
                print(f"it {self.iteration:5d}/{iterations}  {row['steps_per_s']:7.0f} steps/s  "
                      f"ep_len {row.get('Episode/length_s', float('nan')):5.2f} s  "
                      f"kp {row['Reward/keypoint_tracking']:.3f}  joint {row['Reward/joint_tracking']:.3f}  "
                      f"term {row.get('Episode/termination_rate', float('nan')):.2f}  "
                      f"level {row['Curriculum/level']:.1f}  ETA {eta_s / 60:6.1f} min", file=sys.stderr, flush=True)
            if self.iteration % self.cfg.save_interval == 0 or self.iteration == iterations:
                self.save()
        if runner.logger.writer is not None:
            runner.logger.writer.flush()
        return self.history

    def export_policy(self, path: str | Path) -> Path:
        """Write the actor as a self-describing lwbc ``teacher`` checkpoint (inference only).

        The network's raw output is a residual on the reference joint angles of the next control
        step: target = reference + ``action_scale_rad`` * raw (recorded in ``train_config``).
        """
        from lwbc.policies.checkpoint import make_contract, make_meta, save_checkpoint
        from lwbc.policies.teacher import TeacherActor, make_teacher_cfg

        arch = make_teacher_cfg(hidden=self.cfg.hidden_dims)
        actor = TeacherActor(arch)
        state = {k: v for k, v in self.runner.alg.actor.state_dict().items() if not k.startswith("distribution")}
        actor.load_state_dict(state, strict=True)
        train_config = {**cfg_to_json(self.cfg), "iteration": self.iteration, "motions": self.motions_id,
                        "warm_started_from": self.parents,
                        "action_parameterisation": "reference_joint_pos + action_scale * raw"}
        meta = make_meta("teacher", arch.to_dict(), make_contract(action_scale=self.cfg.task.action_scale_rad,
                                                                  action_offset="reference_joint_pos"),
                         train_config=train_config)
        return save_checkpoint(path, actor, meta)

    def close(self) -> None:
        """Release the simulator."""
        self.env.close()
