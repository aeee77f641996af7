"""Interpolation between two commands, in the CVAE latent space and in the text-embedding space.

For every alpha of the grid and every seed one world runs ``length_s`` seconds from the start
clip's first frame:

- ``latent`` (CVAE, torch checkpoints only): z = (1 - alpha) mu(history, a) + alpha mu(history, b),
  both means taken from the same history at every step, then decoded;
- ``text`` (every student; the baseline): the student gets v = (1 - alpha) v_a + alpha v_b as its
  text embedding.

Metrics per (method, alpha, seed) episode, category = the method: ``jerk_m_per_s3`` (mean pelvis
jerk), ``action_rate_rad_per_s`` (mean ||a_t - a_(t-1)|| / dt), ``success`` (no fall),
``direction_deg`` (angle of the pelvis ground displacement in the start heading frame: 0 forward,
+90 to the left; a blend of forward walking and sideways shuffling should fall in between) and
``travel_m``. The endpoint episodes (alpha 0 and 1, where the blend is command a or b itself) also
get ``command_fidelity`` and ``command_fidelity_pass`` against that command's family
(``family_a`` / ``family_b``, else inferred from the text as in
:func:`lwbc.eval.command_fidelity.resolve_family`). ``interpolation.npz`` holds the pelvis ground
paths (seed 0) from the origin.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from lwbc.eval.command_fidelity import SCORE_METRICS, ReferenceSignatures, resolve_family, trace_fidelity
from lwbc.eval.drive import (StudentAdapter, Trace, action_rate_per_step, clip_index_of, experiment_rows,
                             first_fall_steps, jerk_per_step, make_free_task, rollout, steps_for, to_heading_frame)
from lwbc.eval.metrics import compute_success
from lwbc.eval.policies import EvalPolicy
from lwbc.eval.suite import InterpolationCfg
from lwbc.math import yaw_of_quat
from lwbc.sim.randomization import RandomizationCfg

METHODS: tuple[str, ...] = ("latent", "text")
METRICS: tuple[str, ...] = ("jerk_m_per_s3", "action_rate_rad_per_s", "success", "direction_deg", "travel_m")


def travel_direction_deg(base_pos_w: np.ndarray, start_yaw_rad: float) -> float:
    """Angle (deg) of the pelvis ground displacement (T, 3) in the start heading frame; 0 without motion."""
    d = to_heading_frame(np.asarray(base_pos_w)[-1, :2] - np.asarray(base_pos_w)[0, :2], start_yaw_rad)
    return math.degrees(math.atan2(d[1], d[0])) if np.linalg.norm(d) > 0 else 0.0


def blend_embeddings(emb_a: np.ndarray, emb_b: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """(N, D) text embeddings (1 - alpha) a + alpha b for each world's alpha."""
    w = np.asarray(alpha, np.float32).reshape(-1, 1)
    return ((1.0 - w) * np.asarray(emb_a, np.float32) + w * np.asarray(emb_b, np.float32)).astype(np.float32)


def episode_ids(cfg: InterpolationCfg, can_blend_latent: bool) -> list[str]:
    """Planned episode ids (the latent method only where the policy has a latent)."""
    methods = METHODS if can_blend_latent else METHODS[1:]
    return [f"interp:{m}:a={a:.3f}#s{s}" for m in methods for s in range(cfg.seeds) for a in cfg.alphas]


def planned_metrics(cfg: InterpolationCfg, can_blend_latent: bool) -> set[tuple[str, str]]:
    """Every (episode id, metric) the experiment writes (fidelity at the endpoints only)."""
    out = set()
    for episode in episode_ids(cfg, can_blend_latent):
        alpha = float(episode.split("a=")[1].split("#")[0])
        out |= {(episode, m) for m in METRICS + (SCORE_METRICS if alpha in (0.0, 1.0) else ())}
    return out


def _episode_values(trace: Trace, w: int) -> dict[str, float]:
    base = trace.base_pos_w[w]
    yaw0 = float(yaw_of_quat(trace.base_quat_wxyz[w, 0]))
    return {"jerk_m_per_s3": float(np.nanmean(jerk_per_step(base, trace.dt_s))) if trace.steps >= 4 else 0.0,
            "action_rate_rad_per_s": float(np.nanmean(action_rate_per_step(trace.targets_rad[w], trace.dt_s)))
            if trace.steps >= 2 else 0.0,
            "success": compute_success(bool(trace.fallen[w].any())),
            "direction_deg": travel_direction_deg(base, yaw0),
            "travel_m": float(np.linalg.norm(base[-1, :2] - base[0, :2]))}


def run_interpolation(cfg: InterpolationCfg, clips: list, policy: EvalPolicy, seed: int,
                      randomization: RandomizationCfg, artifact_dir: Path, threads: int = 0) -> list[dict[str, object]]:
    """Run both blends over the alpha grid; write ``interpolation.npz``; return the rows."""
    adapter = StudentAdapter(policy)
    start = clip_index_of(clips, cfg.start_clip, "[interpolation] start_clip")
    alphas = np.asarray(cfg.alphas, np.float64)
    plan_alpha = np.tile(alphas, cfg.seeds)
    plan_seed = np.repeat(np.arange(cfg.seeds), len(alphas))
    emb = adapter.encode([cfg.command_a, cfg.command_b])
    ea, eb = (np.repeat(emb[i:i + 1], len(plan_alpha), axis=0) for i in (0, 1))
    traces: dict[str, Trace] = {}
    for method in METHODS:
        if method == "latent" and not adapter.can_blend_latent:
            continue
        task = make_free_task(clips, np.full(len(plan_alpha), start), seed, randomization, threads, policy=policy)
        try:
            if method == "latent":
                controller = adapter.latent_blend_controller(ea, eb, plan_alpha)
            else:
                mixed = blend_embeddings(ea, eb, plan_alpha)
                controller = adapter.text_controller(lambda t, mixed=mixed: mixed)
            traces[method] = rollout(task, controller, steps_for(cfg.length_s, task.dt_s))
        finally:
            task.close()
    rows: list[dict[str, object]] = []
    any_trace = next(iter(traces.values()))
    endpoint = {0.0: resolve_family(cfg.command_a, cfg.family_a or None, clips, adapter.encode)["family"],
                1.0: resolve_family(cfg.command_b, cfg.family_b or None, clips, adapter.encode)["family"]}
    references = ReferenceSignatures(clips)
    com = np.full((len(METHODS), len(alphas), any_trace.steps, 2), np.nan)
    for m, method in enumerate(METHODS):
        trace = traces.get(method)
        if trace is None:
            continue
        survived = first_fall_steps(trace.fallen)
        for w, (alpha, s) in enumerate(zip(plan_alpha, plan_seed)):
            if s == 0:
                path = trace.base_pos_w[w, :, :2]
                com[m, w % len(alphas)] = path - path[0]
            item = f"{method} alpha={alpha:.2f}"
            values = _episode_values(trace, w)
            if float(alpha) in endpoint:
                fid = trace_fidelity(trace, w, str(endpoint[float(alpha)]), references)
                values.update({m: fid[m] for m in SCORE_METRICS})
            rows += experiment_rows(f"interp:{method}:a={alpha:.3f}#s{s}", item, clips[start].name,
                                   str(clips[start].difficulty), int(s), f"{cfg.command_a} | {cfg.command_b}",
                                   int(survived[w]), bool(trace.fallen[w].any()), method, values)
    artifact_dir.mkdir(parents=True, exist_ok=True)
    np.savez(artifact_dir / "interpolation.npz", alpha=alphas, method=np.array(METHODS), com_xy=com,
             time_s=any_trace.time_s, command_a=np.array(cfg.command_a), command_b=np.array(cfg.command_b))
    return rows


__all__ = ["METHODS", "METRICS", "travel_direction_deg", "blend_embeddings", "episode_ids", "planned_metrics",
           "run_interpolation"]
