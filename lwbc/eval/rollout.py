"""Run one simulated G1 with a language-conditioned student following a timed command plan.

The world is never reset: commands switch at their plan times while the robot keeps moving,
as in the paper's LLM-planned sequences. Each distinct command is encoded once (the encoder's
cache) and the policy re-reads the active embedding only every ``1 / text_rate_hz`` seconds,
the paper's lower-rate text encoder: a command switch reaches the policy at the next text
tick. The steps are the evaluation stage's control loop (:func:`lwbc.eval.loop.control_steps`)
on the simulator itself (one free world and no reference clip, so no tracking task), and every
control step is recorded with :class:`~lwbc.eval.mcap_log.RolloutWriter`.

Falls use the tracking task's termination thresholds (pelvis below ``fall_height_m`` or the
base tilted past ``max_tilt_gravity_z``); a fall is a step where the robot goes from upright
to fallen, so a robot that gets up and falls again counts twice. A simulator failure (NaN or
MuJoCo warning; the simulator puts the world back at home) is counted separately.

Command fidelity (:mod:`lwbc.eval.fidelity`): every plan line's time span is summarised as a
behaviour signature (pelvis travel in the heading frame at the line's start, yaw change, hand and
foot heights, pelvis dip and rise, touchdowns per second) and scored against its family's
reference clips (the built-in library by default) over the same duration. The family is the
line's ``[family]`` prefix, else the family of the caption the text equals, else of the caption
nearest to it in the policy's text-embedding space (:func:`lwbc.eval.command_fidelity.resolve_family`);
each per-command entry of the summary reports the family, how it was found, the signature, the
checks and ``command_fidelity``.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from lwbc.errors import LwbcError
from lwbc.eval.command_fidelity import ReferenceSignatures, keypoint_signature, resolve_family
from lwbc.eval.drive import FALL_HEIGHT_M, MAX_TILT_GRAVITY_Z, count_falls, fall_onsets, is_fallen
from lwbc.eval.ghost import CommandGhost
from lwbc.eval.loop import control_steps
from lwbc.eval.mcap_format import make_rollout_metadata
from lwbc.eval.mcap_log import McapLogCfg, RolloutWriter, make_mcap_log_cfg
from lwbc.eval.plan import Plan, PlanProgress
from lwbc.eval.provenance import encoder_for
from lwbc.policies.checkpoint import Policy
from lwbc.sim.batch import BatchedSim, SimCfg, make_sim_cfg
from lwbc.sim.randomization import make_randomization_cfg
from lwbc.text.encoders import TextEncoder, check_encoder_matches
from lwbc.tasks.rewards import compute_keypoint_tracking

DEFAULT_TEXT_RATE_HZ = 10.0
FIDELITY_KEYS: tuple[str, ...] = ("family", "family_source", "family_caption", "family_similarity", "signature",
                                  "command_fidelity", "fidelity_passed", "reference_clip", "checks")
"""Keys command fidelity adds to a run summary (per command; ``command_fidelity`` also overall)."""


def summarize_steps(time_s: np.ndarray, qpos: np.ndarray, targets_rad: np.ndarray, joint_vel: np.ndarray,
                    command_index: np.ndarray, commands: list[dict[str, Any]], dt_s: float,
                    fallen: np.ndarray, sim_failed: np.ndarray,
                    keypoint_pos_w: np.ndarray | None = None,
                    reference_keypoint_pos_w: np.ndarray | None = None) -> dict[str, Any]:
    """Summary numbers of a recorded rollout (shared by ``lwbc run`` and ``lwbc replay --summary``).

    ``commands`` are dicts with ``text``, ``start_s`` and ``duration_s``; per command the
    summary reports the steps actually recorded, pelvis travel and falls.
    """
    steps = len(time_s)
    base = qpos[:, :3]
    fall_steps = np.flatnonzero(np.asarray(fallen, bool))
    out: dict[str, Any] = {
        "steps": int(steps), "duration_s": float(steps * dt_s),
        "planned_duration_s": float(sum(c["duration_s"] for c in commands)),
        "falls": count_falls(fallen), "sim_failures": int(np.sum(sim_failed)),
        "first_fall_s": float(time_s[fall_steps[0]]) if fall_steps.size else None,
        "fallen_fraction": float(np.mean(fallen)) if steps else 0.0,
    }
    if steps:
        step_xy = np.linalg.norm(np.diff(base[:, :2], axis=0), axis=1)
        out.update({
            "mean_base_height_m": float(np.mean(base[:, 2])),
            "base_travel_m": float(np.linalg.norm(base[-1, :2] - base[0, :2])),
            "base_path_length_m": float(np.sum(step_xy)),
            "mean_joint_speed_rad_per_s": float(np.mean(np.abs(joint_vel))),
            "mean_action_rate_rad_per_s": (float(np.mean(np.abs(np.diff(targets_rad, axis=0)))) / dt_s
                                           if steps > 1 else 0.0),
        })
    if keypoint_pos_w is not None and reference_keypoint_pos_w is not None and steps:
        err = np.linalg.norm(keypoint_pos_w - reference_keypoint_pos_w, axis=-1)
        out["mean_keypoint_err_m"] = float(np.mean(err))
        out["mean_keypoint_tracking"] = float(np.mean(compute_keypoint_tracking(keypoint_pos_w,
                                                                               reference_keypoint_pos_w)))
    onsets = fall_onsets(fallen)
    per_command = []
    for i, c in enumerate(commands):
        rows = np.flatnonzero(command_index == i)
        entry = {"text": c["text"], "start_s": float(c["start_s"]), "duration_s": float(c["duration_s"]),
                 "steps": int(rows.size)}
        if rows.size:
            entry["base_travel_m"] = float(np.linalg.norm(base[rows[-1], :2] - base[rows[0], :2]))
            entry["falls"] = int(np.sum(onsets[rows]))
        per_command.append(entry)
    out["commands"] = per_command
    return out


@dataclass(frozen=True)
class RolloutResult:
    """What :func:`run_plan` returns."""

    summary: dict[str, Any]
    """See :func:`summarize_steps`, plus the seed and the output file."""
    out_mcap: Path | None
    """The recording (None when not recorded)."""
    final_qpos: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0))
    """The world's state after the last step."""


def plan_sim_cfg(policy: Policy, seed: int = 0, randomize: bool = True) -> SimCfg:
    """One simulated world on the robot the policy was trained on: its contract fixes the PD gains
    (``leg_natural_freq_hz``; the tracker-era students use 10 Hz, the simulator's default is 30 Hz,
    on which they fall within a second), with the default randomisation and pushes or none."""
    return make_sim_cfg(1, seed=seed, threads=1, randomization=make_randomization_cfg(enabled=randomize),
                        leg_natural_freq_hz=float(policy.contract.leg_natural_freq_hz))


def run_plan(policy: Policy, plan: Plan, out_mcap: str | os.PathLike[str] | None, *, seed: int = 0,
             randomize: bool = True, encoder: TextEncoder | None = None,
             text_rate_hz: float = DEFAULT_TEXT_RATE_HZ, log_cfg: McapLogCfg | None = None,
             metadata: Mapping[str, str] | None = None, checkpoint: str | os.PathLike[str] | None = None,
             suite: str = "plan", reference_clips: list | None = None, fidelity: bool = True,
             progress: PlanProgress | None = None) -> RolloutResult:
    """Run one world with a student ``policy`` through ``plan`` and record it to ``out_mcap``.

    ``encoder`` defaults to the one named in the policy's metadata. ``metadata`` replaces the
    default ``lwbc`` record (built from ``suite``, ``seed``, ``checkpoint`` and the policy).
    ``reference_clips`` are the clips command fidelity compares with (default: the built-in
    library, retargeted once and cached); ``fidelity=False`` leaves command fidelity out.
    ``progress`` (``lwbc run``) is told the simulated time and active command every control step.
    """
    if policy.kind == "teacher":
        raise LwbcError("lwbc run drives a language-conditioned student (cvae or mlp); got a teacher policy, "
                        "which needs a reference motion instead of a text command")
    encoder = encoder or encoder_for(policy.meta)
    check_encoder_matches(policy.meta, encoder)
    sim = BatchedSim(plan_sim_cfg(policy, seed=seed, randomize=randomize))
    try:
        result = _run(policy, plan, out_mcap, sim, seed, randomize, encoder, text_rate_hz, log_cfg, metadata,
                      checkpoint, suite, fidelity, reference_clips, progress)
    finally:
        sim.close()
    return result


def _default_references() -> list:
    """The retargeted built-in library (built once, then read from the cache)."""
    from lwbc.train.run import resolve_motions

    return resolve_motions("builtin")[0]


def plan_families(plan: Plan, clips: list, encode: Callable[[list[str]], np.ndarray]) -> list[dict[str, Any]]:
    """The family of every plan line and how it was found (a bad ``[family]`` names its line)."""
    out = []
    for command in plan.commands:
        try:
            out.append(resolve_family(command.text, command.family or None, clips, encode))
        except LwbcError as err:
            raise LwbcError(f"{plan.source}:{command.line}: {err}") from err
    return out


def plan_fidelity(families: list[dict[str, Any]], command_index: np.ndarray, qpos: np.ndarray,
                  keypoint_pos_w: np.ndarray, fallen: np.ndarray, dt_s: float, clips: list) -> list[dict[str, Any]]:
    """Per plan line (``families`` from :func:`plan_families`): family, signature, checks, ``command_fidelity``."""
    references = ReferenceSignatures(clips)
    out: list[dict[str, Any]] = []
    for i, found in enumerate(families):
        entry: dict[str, Any] = dict(found)
        rows = np.flatnonzero(command_index == i)
        entry.update({"signature": None, "command_fidelity": None, "fidelity_passed": None, "reference_clip": None,
                      "checks": []})
        if rows.size >= 2:
            sig = keypoint_signature(qpos[rows, :3], qpos[rows, 3:7], keypoint_pos_w[rows], dt_s, fallen[rows])
            entry["signature"] = sig.to_dict()
            fid = references.score(str(entry["family"]), sig, int(rows.size), dt_s)
            if fid is not None:
                entry.update({"command_fidelity": fid.command_fidelity, "fidelity_passed": fid.passed,
                              "reference_clip": fid.reference_clip, "checks": [c.to_dict() for c in fid.checks]})
        out.append(entry)
    return out


class _PlanStudent:
    """The student's side of a plan step, for the control loop: ``before`` and the controller.

    The command of a step is the plan's at the step's time; the policy re-reads its text embedding
    only every ``stride`` steps (the lower-rate text encoder), so a switch reaches it at the next
    text tick. ``before`` also keeps the state the step starts from, which the step is recorded with.
    """

    def __init__(self, policy: Policy, sim: BatchedSim, embeddings: np.ndarray, command_index: np.ndarray,
                 time_s: np.ndarray, stride: int, progress: PlanProgress | None) -> None:
        self.policy, self.sim, self.embeddings = policy, sim, embeddings
        self.command_index, self.time_s, self.stride, self.progress = command_index, time_s, stride, progress
        self.emb_index = 0
        """The plan line whose embedding the policy reads now."""
        self.qpos = self.qvel = self.keypoints = np.zeros(0)

    def before(self, k: int) -> None:
        """Tell ``progress`` the time and command of step ``k``; keep the world's state before it."""
        if self.progress is not None:
            self.progress.update(float(self.time_s[k]), int(self.command_index[k]))
        self.qpos, self.qvel = self.sim.qpos[0].copy(), self.sim.qvel[0].copy()
        self.keypoints = self.sim.keypoint_pos_w[0].copy()

    def __call__(self, k: int) -> tuple[np.ndarray, np.ndarray | None]:
        """The policy's targets (1, J) for step ``k`` and its latent (None without one)."""
        if k % self.stride == 0:
            self.emb_index = int(self.command_index[k])
        text_emb = self.embeddings[self.emb_index][None]
        targets = self.policy.act({"proprio": self.sim.proprio_obs(), "text_emb": text_emb})
        return targets, self.policy.latent() if hasattr(self.policy, "latent") else None


def _run(policy: Policy, plan: Plan, out_mcap: str | os.PathLike[str] | None, sim: BatchedSim, seed: int,
         randomize: bool, encoder: TextEncoder, text_rate_hz: float, log_cfg: McapLogCfg | None,
         metadata: Mapping[str, str] | None, checkpoint: str | os.PathLike[str] | None,
         suite: str, fidelity: bool, reference_clips: list | None,
         progress: PlanProgress | None = None) -> RolloutResult:
    """:func:`run_plan` on an open simulator: step through the plan, record every step, summarise."""
    dt = sim.dt_s
    stride = 1.0 / (text_rate_hz * dt)
    if not (text_rate_hz > 0 and stride >= 1 and abs(stride - round(stride)) < 1e-6):
        raise LwbcError(f"text_rate_hz must divide the {1 / dt:g} Hz control rate, got {text_rate_hz!r}")
    stride = int(round(stride))
    n_steps = max(1, int(round(plan.duration_s / dt)))
    time_s = np.arange(n_steps) * dt
    # half a step of slack: a command starting at 4.0 s owns the step stamped 3.99999...
    command_index = plan.command_index_at(time_s + 0.5 * dt)
    starts = plan.start_times_s
    commands = [{"text": c.text, "start_s": float(s), "duration_s": c.duration_s}
                for c, s in zip(plan.commands, starts)]
    embeddings = encoder.encode([c.text for c in plan.commands])
    clips: list = []
    families: list[dict[str, Any]] = []
    if fidelity:  # resolved before simulating, so a bad [family] fails at once
        clips = reference_clips if reference_clips is not None else _default_references()
        families = plan_families(plan, clips, encoder.encode)
    joint_names = list(policy.contract.joint_names)
    ghost = CommandGhost(families, clips) if families else None  # each line's reference clip, for viewers
    writer = None
    if out_mcap is not None:
        record = dict(metadata) if metadata is not None else make_rollout_metadata(
            suite=suite, seed=seed, checkpoint=checkpoint, policy_kind=policy.kind, text_encoder=encoder.id,
            randomization=randomize)
        writer = RolloutWriter(out_mcap, sim.base_model, record, joint_names, dt,
                               cfg=log_cfg or make_mcap_log_cfg(), extra_records={"plan": plan.to_dict()})
    qpos_log = np.zeros((n_steps, sim.qpos.shape[1]))
    targets_log = np.zeros((n_steps, sim.num_actions))
    joint_vel_log = np.zeros((n_steps, sim.num_actions))
    failed_log = np.zeros(n_steps, bool)
    keypoints_log = np.zeros((n_steps, *sim.keypoint_pos_w.shape[1:]))
    policy.reset()
    student = _PlanStudent(policy, sim, embeddings, command_index, time_s, stride, progress)
    try:
        for step in control_steps(sim, student, n_steps, before=student.before):
            k, ci = step.t, int(command_index[step.t])
            qpos, qvel, targets = student.qpos, student.qvel, step.targets
            keypoints_log[k] = student.keypoints
            qpos_log[k], targets_log[k], joint_vel_log[k] = qpos, targets[0], qvel[6:]
            failed_log[k] = bool(step.sim_failed[0])
            if writer is not None:
                shown = ghost.at(ci, float(time_s[k]) - commands[ci]["start_s"], qpos) if ghost else None
                writer.log_step(float(time_s[k]), qpos, qvel, targets[0],
                                dict(commands[ci], index=ci, embedding_index=student.emb_index),
                                latent=None if step.latent is None else step.latent[0],
                                fallen=bool(is_fallen(qpos[None, :3], qpos[None, 3:7])[0]),
                                sim_failed=failed_log[k], torques_nm=sim.actuator_torque[0],
                                reference_qpos=None if shown is None else shown[0],
                                reference_keypoint_pos_w=None if shown is None else shown[1])
        fallen = is_fallen(qpos_log[:, :3], qpos_log[:, 3:7])
        summary = summarize_steps(time_s, qpos_log, targets_log, joint_vel_log, command_index, commands, dt,
                                  fallen, failed_log)
        if fidelity:
            per_line = plan_fidelity(families, command_index, qpos_log, keypoints_log, fallen, dt, clips)
            for entry, extra in zip(summary["commands"], per_line):
                entry.update(extra)
            scores = [e["command_fidelity"] for e in per_line if e["command_fidelity"] is not None]
            summary["command_fidelity"] = float(np.mean(scores)) if scores else None
        summary["seed"] = int(seed)
        summary["randomization"] = bool(randomize)
        summary["out_mcap"] = None if writer is None else str(writer.path)
    except BaseException as error:  # a failed or interrupted run leaves no recording (nor a temporary file)
        if writer is not None:
            writer.abort(error)
        raise
    if writer is not None:
        writer.close(summary={k: v for k, v in summary.items() if k != "out_mcap"})
    return RolloutResult(summary=summary, out_mcap=None if writer is None else writer.path,
                         final_qpos=sim.qpos[0].copy())


__all__ = ["FALL_HEIGHT_M", "MAX_TILT_GRAVITY_Z", "DEFAULT_TEXT_RATE_HZ", "FIDELITY_KEYS", "plan_sim_cfg", "is_fallen", "fall_onsets", "count_falls",
           "summarize_steps", "RolloutResult", "plan_families", "plan_fidelity", "run_plan"]
