"""Run one simulated G1 with a language-conditioned student following a timed command plan.

The world is never reset: commands switch at their plan times while the robot keeps moving,
as in the paper's LLM-planned sequences. Each distinct command is encoded once (the encoder's
cache) and the policy re-reads the active embedding only every ``1 / text_rate_hz`` seconds,
the paper's lower-rate text encoder: a command switch reaches the policy at the next text
tick. Every control step is recorded with :class:`~lwbc.eval.mcap_log.RolloutWriter`.

Falls use the tracking task's termination thresholds (pelvis below ``fall_height_m`` or the
base tilted past ``max_tilt_gravity_z``); a fall is a step where the robot goes from upright
to fallen, so a robot that gets up and falls again counts twice. A simulator failure (NaN or
MuJoCo warning; the simulator puts the world back at home) is counted separately.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from lwbc.errors import LwbcError
from lwbc.eval.mcap_log import McapLogCfg, RolloutWriter, make_mcap_log_cfg, make_rollout_metadata
from lwbc.eval.plan import Plan
from lwbc.eval.provenance import encoder_for
from lwbc.policies.checkpoint import Policy
from lwbc.sim.batch import BatchedSim, make_sim_cfg
from lwbc.sim.randomization import make_randomization_cfg
from lwbc.text.encoders import TextEncoder, check_encoder_matches
from lwbc.train.rewards import compute_keypoint_tracking
from lwbc.train.task import TaskCfg

FALL_HEIGHT_M: float = TaskCfg.fall_height_m
"""Pelvis height below which the robot counts as fallen (the tracking task's threshold)."""
MAX_TILT_GRAVITY_Z: float = TaskCfg.max_tilt_gravity_z
"""Base-frame gravity z above which the robot counts as fallen (tilted past 60 degrees)."""
DEFAULT_TEXT_RATE_HZ = 10.0


def is_fallen(base_pos_w: np.ndarray, base_quat_wxyz: np.ndarray) -> np.ndarray:
    """(T,) fallen flags from pelvis positions (T, 3) and orientations (T, 4, wxyz)."""
    quat = np.asarray(base_quat_wxyz, np.float64)
    quat = quat / np.linalg.norm(quat, axis=-1, keepdims=True)
    # z of the world's down direction seen in the base frame: -(1 - 2 (x^2 + y^2))
    gravity_z_b = -(1.0 - 2.0 * (quat[..., 1] ** 2 + quat[..., 2] ** 2))
    return (np.asarray(base_pos_w)[..., 2] < FALL_HEIGHT_M) | (gravity_z_b > MAX_TILT_GRAVITY_Z)


def fall_onsets(fallen: np.ndarray) -> np.ndarray:
    """(T,) True where the robot goes from upright to fallen (fallen at the first step is an onset)."""
    f = np.asarray(fallen, bool)
    return f & ~np.concatenate([[False], f[:-1]])


def count_falls(fallen: np.ndarray) -> int:
    """Number of upright-to-fallen transitions."""
    return int(np.sum(fall_onsets(fallen)))


def summarize_steps(time_s: np.ndarray, qpos: np.ndarray, targets_rad: np.ndarray, joint_vel: np.ndarray,
                    command_index: np.ndarray, commands: list[dict[str, Any]], dt_s: float,
                    fallen: np.ndarray, sim_failed: np.ndarray,
                    keypoints_pos_w: np.ndarray | None = None,
                    reference_keypoints_pos_w: np.ndarray | None = None) -> dict[str, Any]:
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
    if keypoints_pos_w is not None and reference_keypoints_pos_w is not None and steps:
        err = np.linalg.norm(keypoints_pos_w - reference_keypoints_pos_w, axis=-1)
        out["mean_keypoint_err_m"] = float(np.mean(err))
        out["mean_keypoint_tracking"] = float(np.mean(compute_keypoint_tracking(keypoints_pos_w,
                                                                                reference_keypoints_pos_w)))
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


def run_plan(policy: Policy, plan: Plan, out_mcap: str | os.PathLike[str] | None, *, seed: int = 0,
             randomize: bool = True, encoder: TextEncoder | None = None,
             text_rate_hz: float = DEFAULT_TEXT_RATE_HZ, log_cfg: McapLogCfg | None = None,
             metadata: Mapping[str, str] | None = None, checkpoint: str | os.PathLike[str] | None = None,
             suite: str = "plan") -> RolloutResult:
    """Run one world with a student ``policy`` through ``plan`` and record it to ``out_mcap``.

    ``encoder`` defaults to the one named in the policy's metadata. ``metadata`` replaces the
    default ``lwbc`` record (built from ``suite``, ``seed``, ``checkpoint`` and the policy).
    """
    if policy.kind == "teacher":
        raise LwbcError("lwbc run drives a language-conditioned student (cvae or mlp); got a teacher policy, "
                        "which needs a reference motion instead of a text command")
    encoder = encoder or encoder_for(policy.meta)
    check_encoder_matches(policy.meta, encoder)
    sim = BatchedSim(make_sim_cfg(1, seed=seed, threads=1, randomization=make_randomization_cfg(enabled=randomize)))
    try:
        return _run(policy, plan, out_mcap, sim, seed, randomize, encoder, text_rate_hz, log_cfg, metadata,
                    checkpoint, suite)
    finally:
        sim.close()


def _run(policy: Policy, plan: Plan, out_mcap: str | os.PathLike[str] | None, sim: BatchedSim, seed: int,
         randomize: bool, encoder: TextEncoder, text_rate_hz: float, log_cfg: McapLogCfg | None,
         metadata: Mapping[str, str] | None, checkpoint: str | os.PathLike[str] | None,
         suite: str) -> RolloutResult:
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
    joint_names = list(policy.contract.joint_names)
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
    policy.reset()
    emb_index = 0
    try:
        for k in range(n_steps):
            ci = int(command_index[k])
            if k % stride == 0:
                emb_index = ci
            qpos, qvel = sim.qpos[0].copy(), sim.qvel[0].copy()
            targets = policy.act({"proprio": sim.proprio_obs(), "text_emb": embeddings[emb_index][None]})
            latent = policy.latent() if hasattr(policy, "latent") else None
            info = sim.step(np.asarray(targets, np.float64))
            qpos_log[k], targets_log[k], joint_vel_log[k] = qpos, targets[0], qvel[6:]
            failed_log[k] = bool(info.failed[0])
            if writer is not None:
                writer.log_step(float(time_s[k]), qpos, qvel, targets[0],
                                dict(commands[ci], index=ci, embedding_index=emb_index),
                                latent=None if latent is None else latent[0],
                                fallen=bool(is_fallen(qpos[None, :3], qpos[None, 3:7])[0]),
                                sim_failed=failed_log[k])
        fallen = is_fallen(qpos_log[:, :3], qpos_log[:, 3:7])
        summary = summarize_steps(time_s, qpos_log, targets_log, joint_vel_log, command_index, commands, dt,
                                  fallen, failed_log)
        summary["seed"] = int(seed)
        summary["randomization"] = bool(randomize)
        summary["out_mcap"] = None if writer is None else str(writer.path)
    except BaseException:
        if writer is not None:
            writer.close()
        raise
    if writer is not None:
        writer.close(summary={k: v for k, v in summary.items() if k != "out_mcap"})
    return RolloutResult(summary=summary, out_mcap=None if writer is None else writer.path,
                         final_qpos=sim.qpos[0].copy())


__all__ = ["FALL_HEIGHT_M", "MAX_TILT_GRAVITY_Z", "DEFAULT_TEXT_RATE_HZ", "is_fallen", "fall_onsets", "count_falls",
           "summarize_steps", "RolloutResult", "run_plan"]
