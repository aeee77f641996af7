"""Run a suite's episodes for one policy on the batched tracking task, writing rows as they finish.

Episodes are (clip or command) x seed, seed-major. They run in batches of at most
``max_worlds`` worlds, one world per episode, in one :class:`~lwbc.tasks.tracking.TrackingTask`
whose simulator seed is ``base_seed + batch index``: the batches are fixed by the suite alone,
so the same suite with the same seeds gives identical metrics, and a resumed run reruns a
partly finished batch exactly. Every world starts at its clip's first frame (reference-state
initialisation at t = 0) and is never reset automatically: an episode ends at its planned
length or at its first breach of the success rule (:mod:`lwbc.eval.metrics`: fall, lost
tracking, heading lost, simulator failure), judged here from the simulator state and the
reference (:class:`~lwbc.eval.episode.EpisodeBuffer`). The training task's own terminations are
switched off (:func:`make_eval_task_cfg`) and never read, so a change of training terminations
cannot change what evaluation calls a success. Finished worlds keep stepping with the batch but
are no longer recorded. The steps are the evaluation stage's control loop
(:func:`lwbc.eval.loop.control_steps`), with the policy's ``after_step`` run inside each step.

The push schedule runs from the batch's start (:class:`~lwbc.sim.randomization.PushScheduler`);
every episode records how many pushes it received (metric ``push_count``).

With ``[recording] mcap = true`` every episode is also written to
``<out>/mcap/<policy>/<clip>_seed<k>.mcap`` (:class:`~lwbc.eval.mcap_log.RolloutWriter`; a
``commands`` suite's files also name the command): each step logs the state the policy acted
from, the PD targets it applied, the command text (students), the latent (CVAE) and, for clip
episodes, the reference keypoints of that instant. A file is closed with its metrics when the
episode ends, and every open file is closed (still a valid MCAP file) when the run stops early.

After the episodes, :func:`run_suite` runs the suite's paper-experiment tables
(:mod:`lwbc.eval.experiments`); their rows share ``metrics.csv`` (``experiment`` column,
:mod:`lwbc.eval.results`), and the episodes above are the ``tracking`` experiment.
"""

from __future__ import annotations

import hashlib
import math
import sys
from collections.abc import Iterator
from contextlib import closing
from dataclasses import fields
from pathlib import Path
from typing import Protocol

import numpy as np
import pandas as pd

from lwbc.errors import LwbcError
from lwbc.eval import metrics
from lwbc.eval.episode import EpisodeBuffer, Failure, episode_metrics
from lwbc.eval.loop import ControlStep, TaskStepper, control_steps
from lwbc.eval.mcap_format import make_rollout_metadata
from lwbc.eval.mcap_log import RolloutWriter, make_mcap_log_cfg
from lwbc.eval.policies import EvalPolicy, reference_state
from lwbc.eval.provenance import file_sha256
from lwbc.eval.planning import Episode, batches, make_suite_randomization, plan_episodes
from lwbc.eval.results import (
    CSV_COLUMNS, LEGACY_CSV_COLUMNS, append_csv, episode_csv, episode_rows, file_stem, read_done, read_metrics_csv,
)
from lwbc.eval.suite import SuiteCfg
from lwbc.robot.g1 import make_g1_cfg
from lwbc.sim.randomization import RandomizationCfg
from lwbc.tasks.tracking import TaskCfg, TrackingTask



class SuiteExecutor(Protocol):
    """Runs a suite's unfinished (policy, batch) units elsewhere (:class:`lwbc.eval.distributed.RayExecutor`)."""

    def run_suite(self, suite: SuiteCfg, clips: list, policies: list[EvalPolicy], out_dir: Path, pending: list,
                  finished: set, done: pd.DataFrame, command_table: tuple | None, bar: object) -> None:
        """Run the units, appending their rows to ``out_dir/metrics.csv`` as they finish."""

_TRAINING_TERMINATIONS_OFF: dict[str, float] = {
    "fall_height_m": -math.inf, "max_tilt_gravity_z": math.inf, "max_keypoint_err_m": math.inf,
    "max_keypoint_height_err_m": math.inf,
}
"""Training-task thresholds that can never trigger (set where the task config has the field)."""


def make_eval_task_cfg(num_envs: int, seed: int, threads: int, randomization: RandomizationCfg,
                       overrides: dict[str, object] | None = None) -> TaskCfg:
    """The tracking task of an evaluation batch: no curriculum, no time limit, no training terminations.

    Evaluation applies its own success rule; the task's terminations are switched off, and its
    ``terminated`` flags are never read either. ``overrides`` are the settings the policy's contract
    fixes (PD gains, observation set: ``EvalPolicy.task_overrides``).
    """
    names = {f.name for f in fields(TaskCfg)}
    off = {k: v for k, v in _TRAINING_TERMINATIONS_OFF.items() if k in names}
    return TaskCfg(num_envs=num_envs, seed=seed, threads=threads, randomization=randomization,
                   episode_length_s=1e9, curriculum=False, terminate=False, auto_reset=False, **off,
                   **(overrides or {}))  # type: ignore[arg-type]


def episode_mcap_path(mcap_dir: Path, episode: Episode, source: str) -> Path:
    """``<clip>_seed<k>.mcap``; a commands suite's episodes share a start clip, so the command is added."""
    stem = file_stem(episode.clip)
    if source == "commands":
        digest = hashlib.sha256(episode.command.encode()).hexdigest()[:8]  # commands differing in punctuation
        stem = f"{stem}_{file_stem(episode.command)[:48]}-{digest}"
    return mcap_dir / f"{stem}_seed{episode.seed}.mcap"


class EpisodeRecorder:
    """One open :class:`RolloutWriter` per world of a batch until its episode ends."""

    def __init__(self, mcap_dir: Path, suite: SuiteCfg, policy: EvalPolicy, batch: list[Episode], sim_seed: int,
                 task: TrackingTask) -> None:
        model = task.sim.base_model
        joint_names = [model.joint(j).name for j in range(1, model.njnt)]  # qpos[7:] order
        head = make_rollout_metadata(suite=suite.name, seed=0, policy_kind=policy.kind,
                                     text_encoder=policy.text_encoder or "",
                                     randomization=suite.perturbations.randomization,
                                     pushes=suite.perturbations.pushes, suite_path=suite.source_path,
                                     policy=policy.name, sim_seed=sim_seed, robot_mjcf=policy.robot_mjcf,
                                     robot_mjcf_sha256=file_sha256(policy.robot_mjcf) if policy.robot_mjcf else "")
        # the policy's hash was taken once at load time; rehashing per episode would reread the file
        head.update(checkpoint="" if policy.sha256 is None else policy.source, checkpoint_sha256=policy.sha256 or "")
        self.task = task
        self.dt_s = task.dt_s
        self._before: tuple[np.ndarray, ...] = ()
        self.with_reference = suite.episodes.source == "clips"  # a command episode's clip is only its start pose
        self.commands = [{"text": e.command if policy.needs_text else "", "index": 0, "start_s": 0.0,
                          "duration_s": e.steps * task.dt_s} for e in batch]
        self.writers: list[RolloutWriter | None] = []
        cfg = make_mcap_log_cfg()
        try:
            for w, e in enumerate(batch):
                record = dict(head, seed=str(e.seed), episode=e.episode_id, clip=e.clip, difficulty=e.difficulty,
                              command=e.command, world=str(w), planned_steps=str(e.steps))
                self.writers.append(RolloutWriter(episode_mcap_path(mcap_dir, e, suite.episodes.source), model,
                                                  record, joint_names, task.dt_s, cfg=cfg))
        except BaseException:
            self.close()
            raise

    def log(self, step: int, active: np.ndarray, qpos: np.ndarray, qvel: np.ndarray, targets_rad: np.ndarray,
            latent: np.ndarray | None, reference_keypoint_pos_w: np.ndarray, sim_failed: np.ndarray,
            torques_nm: np.ndarray | None = None, reference_qpos: np.ndarray | None = None) -> None:
        """Record control step ``step`` of the active worlds: the state before it, what was applied, the
        torques it produced and (clip episodes) the reference robot state of that instant."""
        fallen = metrics.is_fallen(qpos[:, :3], qpos[:, 3:7])
        for w in np.flatnonzero(active):
            writer = self.writers[w]
            if writer is not None:
                writer.log_step(step * self.dt_s, qpos[w], qvel[w], targets_rad[w], self.commands[w],
                                latent=None if latent is None else latent[w],
                                reference_keypoint_pos_w=reference_keypoint_pos_w[w] if self.with_reference else None,
                                fallen=bool(fallen[w]),
                                sim_failed=bool(sim_failed[w]),
                                torques_nm=None if torques_nm is None else torques_nm[w],
                                reference_qpos=reference_qpos[w] if self.with_reference and reference_qpos is not None
                                else None)

    def before_step(self, t: int) -> None:
        """Read the state control step ``t`` starts from, which :meth:`after_step` logs it with: the
        robot's qpos and qvel and the reference keypoints (world frame) and robot state of that instant."""
        task = self.task
        qpos, qvel = task.sim.qpos.copy(), task.sim.qvel.copy()
        ref_keypoint_pos_w = task.ref.frame(task.clip, task.time_s).keypoint_pos_w + task.ref_offset_w[:, None, :]
        self._before = (qpos, qvel, ref_keypoint_pos_w, reference_state(task)[0])

    def after_step(self, step: ControlStep, active: np.ndarray) -> None:
        """Log an applied step of the ``active`` worlds (:meth:`log`) with the state read before it."""
        sim = self.task.sim
        qpos, qvel, ref_keypoint_pos_w, ref_qpos = self._before
        self.log(step.t, active, qpos, qvel, sim.last_targets, step.latent, ref_keypoint_pos_w, step.sim_failed,
                 sim.actuator_torque, ref_qpos)

    def finish(self, world: int, summary: dict[str, object]) -> None:
        """Close a finished episode's file with its summary record."""
        writer = self.writers[world]
        if writer is not None:
            writer.close(summary=summary)
            self.writers[world] = None

    def close(self) -> None:
        """Remove every file still open: its episode did not finish (an error or Ctrl-C stopped the
        batch), so it has no row in metrics.csv and ``--resume`` runs and records it again."""
        for writer in self.writers:
            if writer is not None:
                writer.abort()
        self.writers = [None] * len(self.writers)


def run_batch(suite: SuiteCfg, clips: list, policy: EvalPolicy, batch: list[Episode], seed: int, threads: int = 0,
              mcap_dir: Path | None = None) -> Iterator[tuple[Episode, int, Failure, dict[str, float]]]:
    """Run one batch; yield ``(episode, steps, failure, metrics)`` as each episode ends.

    ``failure`` is a :class:`~lwbc.eval.episode.Failure`, falsy when the episode succeeded. With
    ``mcap_dir`` every episode is also recorded there (see the module docstring).
    """
    n = len(batch)
    reference_free = suite.episodes.source == "commands"
    if policy.needs_reference and reference_free:
        raise LwbcError(f"{policy.source}: a {policy.kind} policy tracks a reference clip; suite "
                        f"{suite.name!r} runs text commands (use a student)")
    if policy.needs_text and any(not e.command for e in batch):
        missing = next(e.clip for e in batch if not e.command)
        raise LwbcError(f"clip {missing!r} has no caption, so the student {policy.source} has no command for it")
    task = TrackingTask(make_eval_task_cfg(n, seed, threads, make_suite_randomization(suite),
                                                policy.task_overrides), clips)
    recorder: EpisodeRecorder | None = None
    try:
        task.reset(np.arange(n), clip=np.array([e.clip_index for e in batch]), time_s=np.zeros(n))
        policy.start(task, [e.command for e in batch])
        if mcap_dir is not None:
            recorder = EpisodeRecorder(mcap_dir, suite, policy, batch, seed, task)
        planned = np.array([e.steps for e in batch])
        horizon = int(planned.max())
        sim = task.sim
        buffer = EpisodeBuffer(n, horizon, sim.keypoint_pos_w.shape[1], task.num_actions,
                               sim.foot_contact_force.shape[1], with_reference=not reference_free)
        pushes_at_start = sim.push_count.copy()
        active = np.ones(n, dtype=bool)
        steps = np.zeros(n, dtype=np.int64)

        def control(t: int) -> tuple[np.ndarray, np.ndarray | None]:
            return policy.targets(task), policy.latent()

        for step in control_steps(TaskStepper(task, policy.after_step), control, horizon,
                                  before=None if recorder is None else recorder.before_step):
            if recorder is not None:
                recorder.after_step(step, active)
            reasons = buffer.record(step.t, task, step.sim_failed)
            steps[active] += 1
            ended = active & ((reasons != "") | (steps >= planned))
            for w in np.flatnonzero(ended):
                s = int(steps[w])
                failure = Failure(str(reasons[w]), s * task.dt_s) if reasons[w] else Failure()
                values = episode_metrics(suite.metrics.names, buffer.episode(w, s), bool(failure), s, task.dt_s,
                                         int(sim.push_count[w] - pushes_at_start[w]), int(planned[w]))
                if recorder is not None:
                    recorder.finish(w, {"steps": s, "terminated": bool(failure), "failure_reason": failure.reason,
                                        "metrics": values})
                yield batch[w], s, failure, values
            active &= ~ended
            if not active.any():  # every episode has ended: the batch stops here
                break
    finally:
        if recorder is not None:
            recorder.close()
        task.close()


def run_suite(suite: SuiteCfg, clips: list, policies: list[EvalPolicy], out_dir: Path, resume: bool,
              commands: list[str] | None = None, threads: int = 0,
              command_table: tuple[tuple[str, str, str], ...] | None = None,
              executor: SuiteExecutor | None = None) -> pd.DataFrame:
    """Run every episode for every policy; append rows to ``out_dir/metrics.csv`` as episodes end.

    With ``resume`` the episodes already in ``metrics.csv`` are kept and only the rest run (a
    partly finished batch is rerun whole, deterministically, and only its missing rows written;
    its MCAP files, when recorded, are rewritten with the same content). The suite's experiment
    tables run afterwards (:func:`lwbc.eval.experiments.run_experiments`; ``command_table``
    replaces the generalisation commands). Returns all rows.

    With ``executor`` (:class:`lwbc.eval.distributed.RayExecutor`) the unfinished (policy, batch)
    units and the experiments run on a Ray cluster instead, with the same seeds; the file ends
    up with the same rows in the same order as a local run writes them.
    """
    from lwbc.eval.experiments import run_experiments

    from tqdm import tqdm

    csv_path = out_dir / "metrics.csv"
    out_dir.mkdir(parents=True, exist_ok=True)
    done = read_done(csv_path, suite.metrics.names) if resume else pd.DataFrame(columns=list(CSV_COLUMNS))
    done.to_csv(csv_path, index=False, na_rep="nan")  # rewritten whole: drops any row cut off mid-write
    finished = set(zip(done["policy"], done["episode"]))
    dt_s = 1.0 / make_g1_cfg().control_hz
    episodes = plan_episodes(suite, clips, dt_s, commands)
    groups = batches(episodes, suite.episodes.max_worlds)
    total = len(episodes) * len(policies)
    pending = [(p, index, batch) for p, policy in enumerate(policies) for index, batch in enumerate(groups)
               if not all((policy.name, e.episode_id) in finished for e in batch)]
    with tqdm(total=total, initial=len(finished), desc=f"eval {suite.name}", unit="episode",
              file=sys.stderr, dynamic_ncols=True) as bar:
        if executor is not None:
            executor.run_suite(suite, clips, policies, out_dir, pending, finished, done, command_table, bar)
            return read_done(csv_path, suite.metrics.names)
        for p, index, batch in pending:
            policy = policies[p]
            seed = suite.episodes.base_seed + index
            mcap_dir = out_dir / "mcap" / file_stem(policy.name) if suite.recording.mcap else None
            # closing(): a Ctrl-C while a row is written still closes the batch's MCAP files at once
            with closing(run_batch(suite, clips, policy, batch, seed, threads, mcap_dir)) as ended:
                for episode, steps, failure, values in ended:
                    if (policy.name, episode.episode_id) in finished:
                        continue
                    append_csv(csv_path, episode_csv(policy.name, episode, steps, failure, values))
                    finished.add((policy.name, episode.episode_id))
                    bar.update(1)
    run_experiments(suite, clips, policies, out_dir, done, CSV_COLUMNS, threads, command_table)
    return read_done(csv_path, suite.metrics.names)


__all__ = ["CSV_COLUMNS", "LEGACY_CSV_COLUMNS", "read_metrics_csv", "Episode", "make_eval_task_cfg",
           "make_suite_randomization", "plan_episodes", "batches", "episode_metrics", "file_stem",
           "episode_mcap_path", "EpisodeRecorder", "run_batch", "episode_rows", "episode_csv", "append_csv",
           "run_suite", "SuiteExecutor"]
