"""Transitions: command sequences without reset (e.g. wave -> run -> stop -> wave).

Each sequence runs in one world from the start clip's first frame; command i is active on
``[i hold_s, (i + 1) hold_s)`` and reaches the student at once (the text embedding switches at
that step). Per step the pelvis jerk (m/s^3) and the action rate ||a_t - a_(t-1)|| / dt (rad/s)
are recorded. Metrics per (sequence, seed) episode:

- ``success`` (no fall) and ``falls`` (upright-to-fallen transitions);
- ``switch_peak_jerk_m_per_s3`` / ``switch_peak_action_rate_rad_per_s``: mean over switches of the
  peak within +-``window_s`` of the switch;
- ``steady_jerk_m_per_s3`` / ``steady_action_rate_rad_per_s``: mean outside every switch window
  (the first 0.5 s, where the history fills, excluded);
- ``jerk_ratio`` / ``action_rate_ratio``: switch peak over steady mean (about 1 or a little above for
  smooth transitions; much larger for a jolt at the switch).

- ``command_fidelity`` / ``command_fidelity_pass``: each command's hold, scored against its command
  family's reference clips (:mod:`lwbc.eval.fidelity`), averaged over the sequence's commands (the
  pass metric is the share of commands whose every check passed). A command's family is the suite's
  ``families`` entry, else that of the clip whose caption it is, else of the nearest caption in the
  policy's text-embedding space (:func:`lwbc.eval.command_fidelity.resolve_family`).

A one-command sequence has no switch: its switch metrics are NaN. ``transitions.npz`` holds the
seed-0 timelines and per command ``segment_family``, ``segment_fidelity`` and ``segment_pass``
(NaN-padded past a sequence's end).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lwbc.eval.command_fidelity import SCORE_METRICS, ReferenceSignatures, resolve_family, trace_fidelity
from lwbc.eval.drive import (StudentAdapter, action_rate_per_step, clip_index_of, experiment_rows, first_fall_steps,
                             jerk_per_step, make_free_task, rollout, steps_for)
from lwbc.eval.rollout import count_falls
from lwbc.eval.policies import EvalPolicy
from lwbc.eval.suite import TransitionsCfg
from lwbc.sim.randomization import RandomizationCfg

METRICS: tuple[str, ...] = ("success", "falls", "switch_peak_jerk_m_per_s3", "steady_jerk_m_per_s3", "jerk_ratio",
                            "switch_peak_action_rate_rad_per_s", "steady_action_rate_rad_per_s", "action_rate_ratio",
                            *SCORE_METRICS)
SETTLE_S = 0.5
"""Initial time excluded from the steady-state statistics."""


def switch_statistics(signal: np.ndarray, time_s: np.ndarray, switch_times_s: list[float],
                      window_s: float) -> tuple[float, float]:
    """(mean peak within +-window of each switch, mean outside all windows and the settle time); NaN-safe."""
    x, t = np.asarray(signal, np.float64), np.asarray(time_s, np.float64)
    near = np.zeros(len(t), bool)
    peaks = []
    for switch in switch_times_s:
        window = np.abs(t - switch) <= window_s
        near |= window
        values = x[window & np.isfinite(x)]
        if values.size:
            peaks.append(float(values.max()))
    steady = x[~near & (t >= SETTLE_S) & np.isfinite(x)]
    return (float(np.mean(peaks)) if peaks else float("nan"),
            float(np.mean(steady)) if steady.size else float("nan"))


def _nanmean(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    return float(x.mean()) if x.size else float("nan")


def _ratio(a: float, b: float) -> float:
    return a / b if np.isfinite(a) and np.isfinite(b) and b > 0 else float("nan")


def sequence_families(cfg: TransitionsCfg, clips: list, encode) -> list[list[str]]:
    """The command family of every command of every sequence (see the module docstring)."""
    found: dict[str, str] = {}
    out = []
    for k, seq in enumerate(cfg.sequences):
        given = cfg.families[k] if cfg.families else ("",) * len(seq)
        row = []
        for text, family in zip(seq, given):
            if family:
                row.append(str(resolve_family(text, family, clips, encode)["family"]))
            else:
                if text not in found:
                    found[text] = str(resolve_family(text, None, clips, encode)["family"])
                row.append(found[text])
        out.append(row)
    return out


def episode_ids(cfg: TransitionsCfg) -> list[str]:
    """Planned episode ids, seed-major."""
    return [f"trans:{' -> '.join(seq)}#s{s}" for s in range(cfg.seeds) for seq in cfg.sequences]


def run_transitions(cfg: TransitionsCfg, clips: list, policy: EvalPolicy, seed: int, randomization: RandomizationCfg,
                    artifact_dir: Path, threads: int = 0) -> list[dict[str, object]]:
    """Run every sequence; write ``transitions.npz``; return the rows."""
    adapter = StudentAdapter(policy)
    start = clip_index_of(clips, cfg.start_clip, "[transitions] start_clip")
    plan = [(s, seq) for s in range(cfg.seeds) for seq in cfg.sequences]
    longest = max(len(seq) for seq in cfg.sequences)
    texts = sorted({t for seq in cfg.sequences for t in seq})
    table = adapter.encode(texts)
    families = sequence_families(cfg, clips, adapter.encode)
    task = make_free_task(clips, np.full(len(plan), start), seed, randomization, threads, policy=policy)
    try:
        hold = steps_for(cfg.hold_s, task.dt_s)
        steps = hold * longest
        # command i of a sequence is active from step i * hold; a shorter sequence holds its last command
        index = np.array([[min(t // hold, len(seq) - 1) for t in range(steps)] for _, seq in plan])
        emb = np.stack([table[[texts.index(seq[i]) for i in index[w]]] for w, (_, seq) in enumerate(plan)], axis=1)
        trace = rollout(task, adapter.text_controller(lambda t: emb[t]), steps)
    finally:
        task.close()
    time_s = trace.time_s - trace.dt_s  # the instant each step's command was given
    jerk = jerk_per_step(trace.base_pos_w, trace.dt_s)
    rate = action_rate_per_step(trace.targets_rad, trace.dt_s)
    survived = first_fall_steps(trace.fallen)
    references = ReferenceSignatures(clips)
    seg_fid = np.full((len(plan), longest), np.nan)
    seg_pass = np.full((len(plan), longest), np.nan)
    rows: list[dict[str, object]] = []
    for w, (s, seq) in enumerate(plan):
        for i in range(len(seq)):
            values = trace_fidelity(trace, w, families[w % len(cfg.sequences)][i], references,
                                      slice(i * hold, (i + 1) * hold))
            seg_fid[w, i], seg_pass[w, i] = values["command_fidelity"], values["command_fidelity_pass"]
        switches = [i * hold * trace.dt_s for i in range(1, len(seq))]
        peak_j, steady_j = switch_statistics(jerk[w], time_s, switches, cfg.window_s)
        peak_a, steady_a = switch_statistics(rate[w], time_s, switches, cfg.window_s)
        fell = bool(trace.fallen[w].any())
        values = {"success": 0.0 if fell else 1.0, "falls": float(count_falls(trace.fallen[w])),
                  "switch_peak_jerk_m_per_s3": peak_j, "steady_jerk_m_per_s3": steady_j,
                  "jerk_ratio": _ratio(peak_j, steady_j), "switch_peak_action_rate_rad_per_s": peak_a,
                  "steady_action_rate_rad_per_s": steady_a, "action_rate_ratio": _ratio(peak_a, steady_a),
                  "command_fidelity": _nanmean(seg_fid[w, :len(seq)]),
                  "command_fidelity_pass": _nanmean(seg_pass[w, :len(seq)])}
        name = " -> ".join(seq)
        rows += experiment_rows(f"trans:{name}#s{s}", name, clips[start].name, str(clips[start].difficulty), s,
                               name, int(survived[w]), fell, "", values)
    first = [w for w, (s, _) in enumerate(plan) if s == 0]
    artifact_dir.mkdir(parents=True, exist_ok=True)
    np.savez(artifact_dir / "transitions.npz", time_s=time_s, command_index=index[first].astype(np.int64),
             jerk=jerk[first], action_rate=rate[first], fallen=trace.fallen[first],
             sequences=np.array([" -> ".join(plan[w][1]) for w in first]),
             segment_family=np.array([f + [""] * (longest - len(f)) for f in families]),
             segment_fidelity=seg_fid[first], segment_pass=seg_pass[first])
    return rows


__all__ = ["METRICS", "SETTLE_S", "switch_statistics", "sequence_families", "episode_ids", "run_transitions"]
