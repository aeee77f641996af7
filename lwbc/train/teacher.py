"""PPO teacher training with rsl-rl's OnPolicyRunner, checkpoints with exact resume.

The runner, PPO, the actor-critic MLPs (512-256-128, ELU, empirical observation normalisation)
and the symmetry extension (data augmentation + mirror loss, ``lambda_sym``) are rsl-rl's. This
module only configures them, drives the iterations (so progress, curriculum and checkpoints are
ours) and saves everything needed to continue a run bit-for-bit: network and optimiser state,
PPO's adaptive learning rate, torch's RNG, and the full task state (simulator states, random
streams, curriculum, episode buffers).

Several processes: ``torchrun --nproc-per-node N -m lwbc train teacher …`` runs rsl-rl's PPO on
N CPU ranks over gloo (:mod:`lwbc.train.distributed`): each rank steps ``--envs`` worlds of its
own (seed ``seed + rank``), gradients are all-reduced, only rank 0 writes. A checkpoint holds
the shared state once and every rank's task state (``ranks``). Resuming on the same number of
ranks continues every rank exactly; on another number, rank r < the saved count continues saved
rank r's worlds, random streams and curriculum, a rank beyond it starts fresh worlds from its own
seed (its curriculum starts over), and saved ranks beyond the new count are dropped. The number
of worlds per rank must stay the same.
"""

from __future__ import annotations

import json
import logging
import sys
import time
from contextlib import redirect_stdout
from pathlib import Path

import numpy as np
import torch

from lwbc.errors import LwbcError, short_reason
from lwbc.policies.activations import use_fast_elu
from lwbc.tasks.tracking import TrackingTask
from lwbc.train import distributed
from lwbc.train.states import latest_state, pack_history, state_path, unpack_history, write_state
from lwbc.train.teacher_cfg import (  # noqa: F401 (named here too)
    LEGACY_DEFAULTS,
    READABLE_TRAIN_STATE_VERSIONS,
    TRAIN_STATE_VERSION,
    TeacherTrainCfg,
    _learning_config,
    _upgraded,
    cfg_to_json,
    make_teacher_train_cfg,
    runner_cfg,
    upgrade_config,
)
from lwbc.train.vecenv import TrackingVecEnv

log = logging.getLogger(__name__)


def check_finite(alg: object) -> None:
    """Stop training with one message when an update produced a NaN or inf parameter (rsl-rl's
    ``check_for_nan`` only guards its own loop, which lwbc does not use)."""
    for net_name in ("actor", "critic"):
        for name, param in getattr(alg, net_name).named_parameters():
            if not torch.isfinite(param).all():
                raise LwbcError(f"PPO update produced non-finite values in {net_name}.{name}; "
                                "lower the learning rate or resume from an earlier training state")


JOINT_GROUPS: dict[str, tuple[int, ...]] = {}
"""Action indices of the legs, waist and arms (for per-group std logging); filled on first use."""


def _joint_groups() -> dict[str, tuple[int, ...]]:
    if not JOINT_GROUPS:
        from lwbc.robot.joints import JOINT_NAMES_27, LEG_JOINTS

        JOINT_GROUPS["legs"] = tuple(i for i, j in enumerate(JOINT_NAMES_27) if j in LEG_JOINTS)
        JOINT_GROUPS["waist"] = tuple(i for i, j in enumerate(JOINT_NAMES_27) if j.startswith("waist"))
        JOINT_GROUPS["arms"] = tuple(i for i in range(len(JOINT_NAMES_27))
                                     if i not in JOINT_GROUPS["legs"] and i not in JOINT_GROUPS["waist"])
    return JOINT_GROUPS


def standard_tags(alg: object, logs: dict[str, list[float]], fps: float, task: TrackingTask) -> dict[str, float]:
    """rsl-rl's usual TensorBoard tags (so lwbc runs overlay with other rsl-rl runs), the
    learning rate and the action noise per joint group."""
    dist = alg.actor.distribution  # type: ignore[attr-defined]
    if hasattr(dist, "std_param"):
        std = dist.std_param.detach().clamp(*dist.std_range).numpy()
    else:
        std = dist.log_std_param.detach().clamp(*dist.log_std_range).exp().numpy()
    out = {"Loss/learning_rate": float(alg.learning_rate), "Policy/mean_std": float(std.mean()),  # type: ignore[attr-defined]
           "Perf/total_fps": float(fps)}
    for group, index in _joint_groups().items():
        out[f"Policy/std_{group}"] = float(std[list(index)].mean())
    if "/Episode/length_s" in logs:
        out["Train/mean_episode_length"] = float(np.mean(logs["/Episode/length_s"])) / task.dt_s
    reward_terms = [v for k, v in logs.items() if k.startswith("/Reward/")]
    if reward_terms:
        weights = task.weights
        out["Train/mean_reward"] = float(sum(weights[k[len("/Reward/"):]] * np.mean(v) for k, v in logs.items()
                                             if k.startswith("/Reward/")) * task.dt_s)
    return out


class TeacherTrainer:
    """Builds the task, the rsl-rl runner and drives training with checkpoints."""

    keep_checkpoints = 3
    """Training states kept on disk (each ~9 MB); older ones are deleted after a save."""

    def __init__(self, cfg: TeacherTrainCfg, clips: list, out_dir: str | Path, motions_id: str) -> None:
        self.cfg = cfg
        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.motions_id = motions_id
        self.dist = distributed.setup()
        """This process's rank (one process: rank 0 of 1)."""
        torch.manual_seed(cfg.task.seed + self.dist.rank)
        torch.set_num_threads(distributed.rank_threads(cfg.torch_threads, self.dist))
        self.task = TrackingTask(distributed.rank_task_cfg(cfg.task, self.dist), clips)
        self.env = TrackingVecEnv(self.task)
        with redirect_stdout(sys.stderr):
            self.runner = distributed.make_runner(self.env, runner_cfg(cfg), str(self.out_dir / "tb"), self.dist)
        use_fast_elu(self.runner.alg.actor)
        use_fast_elu(self.runner.alg.critic)
        self.iteration = 0
        self.history: list[dict] = []
        self.parents: list[dict] = []
        """Runs this one was warm-started from (checkpoint, iteration, configuration), oldest first."""

    # -- checkpoints -------------------------------------------------------------------------
    def checkpoint_path(self, iteration: int) -> Path:
        """Where the training state of an iteration is written."""
        return state_path(self.out_dir, iteration)

    def save(self) -> Path:
        """Write the full training state (exact resume) and update ``latest``.

        With several ranks every rank calls it: their task states are gathered and rank 0 writes."""
        arrays, task_json = self.task.get_state()
        mine = {"torch_rng": torch.get_rng_state(),
                "task_arrays": {k: torch.from_numpy(np.ascontiguousarray(v)) for k, v in arrays.items()},
                "task_json": task_json, "obs": self.env._obs.clone()}
        ranks = distributed.gather_to_main(mine, self.dist)
        path = self.checkpoint_path(self.iteration)
        if ranks is None:
            return path
        state = {
            "format": "lwbc-teacher-train", "version": TRAIN_STATE_VERSION,
            "iteration": self.iteration, "alg": self.runner.alg.save(),
            "learning_rate": float(self.runner.alg.learning_rate), **ranks[0],
            "config_json": json.dumps(cfg_to_json(self.cfg)), "motions": self.motions_id,
            "history_zjson": pack_history(self.history), "parents_json": json.dumps(self.parents),
            "world_size": self.dist.world_size, "ranks": ranks[1:],
        }
        return write_state(path, state, self.keep_checkpoints)

    @staticmethod
    def _read_state(path: Path) -> dict:
        try:
            state = torch.load(path, weights_only=True)
        except Exception as error:
            raise LwbcError(f"{path}: not a readable teacher training checkpoint ({short_reason(error)})") from None
        if not isinstance(state, dict) or state.get("format") != "lwbc-teacher-train":
            kind = "a policy checkpoint" if isinstance(state, dict) and "lwbc_meta_json" in state else "not one"
            raise LwbcError(f"{path}: not a teacher training state ({kind}); give a run folder or its "
                            "checkpoints/train_*.pt written by `lwbc train teacher`")
        if state.get("version") not in READABLE_TRAIN_STATE_VERSIONS:
            raise LwbcError(f"{path}: teacher training state version {state.get('version')!r}, "
                            f"this lwbc reads versions {', '.join(map(str, READABLE_TRAIN_STATE_VERSIONS))}")
        return state

    def _read_shared(self, path: Path) -> dict:
        """:meth:`_read_state` on rank 0, handed to every rank."""
        return distributed.on_main(lambda: self._read_state(path), self.dist)

    def load(self, path: str | Path) -> None:
        """Restore a training state written by :meth:`save` (same configuration, same worlds per rank;
        any number of ranks: see the module docstring)."""
        path = Path(path)
        state = self._read_shared(path)
        saved_envs = json.loads(state["config_json"])["task"]["num_envs"]
        if saved_envs != self.cfg.task.num_envs:
            raise LwbcError(f"{path}: the run steps {saved_envs} worlds per process, this resume {self.cfg.task.num_envs}; "
                            f"resume with --envs {saved_envs} (the number of processes may change)")
        if _learning_config(_upgraded(json.loads(state["config_json"]))) != _learning_config(cfg_to_json(self.cfg)):
            raise LwbcError(f"{path}: was written with a different configuration; resume with the same options")
        self._restore(state, task=True)
        self.parents = json.loads(state.get("parents_json", "[]"))

    def warm_start(self, path: str | Path) -> None:
        """Continue another run's training state under this run's (different) PPO settings.

        Networks, observation normalisers, optimiser and (under the adaptive schedule) learning
        rate, iteration count and
        history carry over, and so does the regularisers' phase-in (the env steps taken); the simulator
        and curriculum carry over when the task configuration is the same; the parent's checkpoint, iteration and configuration are recorded in
        ``parents`` (saved with every state and exported with the policy).
        """
        path = Path(path)
        state = self._read_shared(path)
        parent_cfg = _upgraded(json.loads(state["config_json"]))
        if parent_cfg["hidden_dims"] != list(self.cfg.hidden_dims):
            raise LwbcError(f"{path}: network {parent_cfg['hidden_dims']} differs from this run's "
                            f"{list(self.cfg.hidden_dims)}; a warm start keeps the network")
        # the task state (worlds, curriculum, start-phase counts) carries over only onto the same task and clips
        same_task = (_learning_config(parent_cfg)["task"] == _learning_config(cfg_to_json(self.cfg))["task"]
                     and state.get("motions") == self.motions_id)
        self._restore(state, task=same_task)
        if self.cfg.schedule == "fixed":  # a fixed rate is a setting of this run, not state to inherit
            self._set_learning_rate(self.cfg.learning_rate)
        self.parents = [*json.loads(state.get("parents_json", "[]")),
                        {"checkpoint": str(path), "iteration": int(state["iteration"]), "config": parent_cfg}]

    def _set_learning_rate(self, rate: float) -> None:
        """PPO's learning rate and every Adam parameter group's, together."""
        self.runner.alg.learning_rate = float(rate)
        for group in self.runner.alg.optimizer.param_groups:
            group["lr"] = self.runner.alg.learning_rate

    def _restore(self, state: dict, task: bool) -> None:
        self.runner.alg.load(state["alg"], None, strict=True)
        self._set_learning_rate(state["learning_rate"])
        mine = distributed.rank_state(state, self.dist)  # None: a rank the saved run did not have
        if mine is not None:
            torch.set_rng_state(mine["torch_rng"])
        if task and mine is not None:
            self.task.set_state({k: v.numpy() for k, v in mine["task_arrays"].items()}, mine["task_json"])
            self.env._obs = mine["obs"]
        elif mine is not None:
            # the regularisers' phase-in follows the policy's experience, not the run folder: a warm
            # start onto another task or library must not drop a trained policy back to 10 % penalties
            self.task.env_steps_total = int(json.loads(mine["task_json"]).get("env_steps_total", 0))
        self.iteration = int(state["iteration"])
        self.history = unpack_history(state)

    def latest_checkpoint(self) -> Path | None:
        """The newest training state in ``out_dir``, if any (rank 0's answer on every rank)."""
        return distributed.on_main(lambda: latest_state(self.out_dir), self.dist)

    # -- training ----------------------------------------------------------------------------
    def train(self, iterations: int, progress: bool = True, cpu_budget_s: float | None = None) -> list[dict]:
        """Run PPO iterations up to ``iterations`` in total, saving every ``save_interval``.

        ``cpu_budget_s`` stops earlier, after the iteration at which the run has used that much CPU
        time in total (all threads, summed over resumes: ``cpu_s_total``), and saves: A/B runs
        compare at equal CPU time."""
        runner, alg = self.runner, self.runner.alg
        alg.train_mode()
        if self.dist.is_distributed:
            alg.broadcast_parameters()  # every rank starts from rank 0's networks
        runner.logger.init_logging_writer()
        progress = progress and self.dist.is_main
        obs = self.env.get_observations()
        start_iteration, t_start = self.iteration, time.time()
        steps_per_iteration = self.cfg.num_steps_per_env * self.env.num_envs * self.dist.world_size
        update_threads = distributed.rank_threads(self.cfg.torch_threads, self.dist)
        collect_threads = self.cfg.collect_torch_threads or update_threads
        track_key = "Reward/keypoint_tracking" if "keypoint_tracking" in self.task.weights else "Reward/body_pos"
        track_label = "keypoint" if track_key.endswith("keypoint_tracking") else "body"
        cpu_mark = time.process_time()
        cpu_total = float(self.history[-1].get("cpu_s_total", 0.0)) if self.history else 0.0
        while self.iteration < iterations:
            t0 = time.time()
            logs: dict[str, list[float]] = {}
            torch.set_num_threads(collect_threads)
            with torch.inference_mode():
                for _ in range(self.cfg.num_steps_per_env):
                    actions = alg.act(obs)
                    obs, rewards, dones, extras = self.env.step(actions)
                    alg.process_env_step(obs, rewards, dones, extras)
                    for k, v in extras["log"].items():
                        logs.setdefault(k, []).append(float(v))
                alg.compute_returns(obs)
            t_collect = time.time() - t0
            rollout = distributed.digest([alg.storage.rewards, alg.storage.actions]) if self.dist.is_distributed else ""
            torch.set_num_threads(update_threads)
            with redirect_stdout(sys.stderr):
                losses = alg.update()
            check_finite(alg)
            t_learn = time.time() - t0 - t_collect
            self.iteration += 1
            cpu_s = distributed.sum_over_ranks(time.process_time() - cpu_mark, self.dist)  # every rank's CPU time
            row = {"iteration": self.iteration, "steps_per_s": steps_per_iteration / (t_collect + t_learn),
                   "collect_s": t_collect, "learn_s": t_learn, "cpu_s_total": cpu_total + cpu_s,
                   **{f"Loss/{k}": float(v) for k, v in losses.items()},
                   **{k.lstrip("/"): float(np.mean(v)) for k, v in logs.items()},
                   **standard_tags(alg, logs, steps_per_iteration / (t_collect + t_learn), self.task)}
            if self.dist.is_distributed:  # ranks' digests: parameters equal (else an error), rollouts their own
                row.update(distributed.check_in_sync(alg, rollout, self.dist))
            self.history.append(row)
            cpu_total, cpu_mark = row["cpu_s_total"], time.process_time()
            writer = runner.logger.writer
            if writer is not None:
                for k, v in row.items():
                    if k != "iteration" and isinstance(v, (int, float)):
                        writer.add_scalar(k, v, self.iteration)
            if progress:
                done = self.iteration - start_iteration
                eta_s = (time.time() - t_start) / done * (iterations - self.iteration)
                log.info(f"it {self.iteration:5d}/{iterations}  {row['steps_per_s']:7.0f} steps/s  "
                         f"ep_len {row.get('Episode/length_s', float('nan')):5.2f} s  "
                         f"{track_label} {row[track_key]:.3f}  reward {row.get('Train/mean_reward', float('nan')):.3f}  "
                         f"term {row.get('Episode/termination_rate', float('nan')):.2f}  "
                         f"level {row['Curriculum/level']:.1f}  ETA {eta_s / 60:6.1f} min")
            over_budget = cpu_budget_s is not None and row["cpu_s_total"] >= cpu_budget_s
            if self.iteration % self.cfg.save_interval == 0 or self.iteration == iterations or over_budget:
                self.save()
            if over_budget:
                break
        if runner.logger.writer is not None:
            runner.logger.writer.flush()
        return self.history

    def export_policy(self, path: str | Path) -> Path:
        """Write the actor as a self-describing lwbc ``teacher`` checkpoint (inference only;
        :func:`write_teacher_checkpoint`)."""
        if not self.dist.is_main:  # rank 0 writes it
            return Path(path)
        return write_teacher_checkpoint(path, self.runner.alg.actor.state_dict(), self.cfg, self.iteration,
                                       self.motions_id, self.parents, self.task.action_scale)

    def close(self) -> None:
        """Release the simulator; with several ranks, wait for all and end the process group."""
        self.env.close()
        distributed.shutdown(self.dist)


def write_teacher_checkpoint(path: str | Path, actor_state: dict, cfg: TeacherTrainCfg, iteration: int,
                             motions_id: str, parents: list[dict], action_scale: np.ndarray) -> Path:
    """Write an rsl-rl actor's weights (``actor_state``, its distribution dropped) as a
    self-describing lwbc ``teacher`` checkpoint of a run with configuration ``cfg``.

    The network's raw output is a residual on the reference joint angles of the next control
    step: target = reference + ``action_scale`` * raw (recorded in ``train_config``)."""
    from lwbc.policies.checkpoint import make_contract, make_meta, save_checkpoint
    from lwbc.policies.teacher import TeacherActor, make_teacher_cfg
    from lwbc.sim.layout import TEACHER_REFERENCE_LAYOUTS, size

    reference_layout = TEACHER_REFERENCE_LAYOUTS[cfg.task.observation]
    arch = make_teacher_cfg(hidden=cfg.hidden_dims, reference_dim=size(reference_layout))
    actor = TeacherActor(arch)
    actor.load_state_dict({k: v for k, v in actor_state.items() if not k.startswith("distribution")}, strict=True)
    train_config = {**cfg_to_json(cfg), "iteration": int(iteration), "motions": motions_id,
                    "warm_started_from": parents,
                    "action_parameterisation": "reference_joint_pos + action_scale * raw"}
    contract = make_contract(action_scale=tuple(float(x) for x in action_scale),
                             action_offset="reference_joint_pos", reference_layout=reference_layout,
                             leg_natural_freq_hz=cfg.task.leg_natural_freq_hz)
    meta = make_meta("teacher", arch.to_dict(), contract, train_config=train_config)
    return save_checkpoint(path, actor, meta)
