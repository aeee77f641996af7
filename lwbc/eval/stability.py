"""Stability: survival over long episodes under the paper's perturbations (randomisation and pushes).

Each (clip, seed) episode starts at the clip's first frame and runs ``length_s`` seconds (the paper:
1,000 steps = 20 s, pushes every 10-15 s of up to +-1 m/s); the reference holds the clip's last
frame once it ends. Teachers track the clip; students follow its first caption. Only a fall (or a
simulator failure) ends an episode early: tracking errors do not, because the question is whether
the robot stays up. Metrics: ``success`` (no fall) and ``stability`` (no fall over at least
min(1000, planned) steps, so a shortened suite counts its own length).
"""

from __future__ import annotations

import numpy as np

from lwbc.errors import LwbcError
from lwbc.eval.drive import (experiment_rows, first_fall_steps, make_free_task, policy_controller, rollout,
                             steps_for)
from lwbc.eval.metrics import STABILITY_STEPS, compute_stability
from lwbc.eval.policies import EvalPolicy
from lwbc.eval.suite import StabilityCfg
from lwbc.sim.randomization import RandomizationCfg

METRICS: tuple[str, ...] = ("stability", "success")


def stability_values(fallen: np.ndarray, planned_steps: int) -> dict[str, float]:
    """The metrics of one world's (T,) fallen flags."""
    f = np.asarray(fallen, bool)
    fell = bool(f.any())
    survived = int(np.argmax(f)) + 1 if fell else len(f)
    return {"stability": compute_stability(fell, survived, min(STABILITY_STEPS, planned_steps)),
            "success": 0.0 if fell else 1.0}


def _items(cfg: StabilityCfg, clips: list, where: str) -> list[int]:
    names = [c.name for c in clips]
    for name in cfg.clips:
        if name not in names:
            raise LwbcError(f"{where}: [stability] clip {name!r} is not in the motion library; "
                            f"clips: {', '.join(names[:30])}")
    return [names.index(n) for n in cfg.clips] if cfg.clips else list(range(len(clips)))


def episode_ids(cfg: StabilityCfg, clips: list, where: str) -> list[str]:
    """Planned episode ids, seed-major."""
    return [f"stab:{clips[i].name}#s{s}" for s in range(cfg.seeds) for i in _items(cfg, clips, where)]


def run_stability(cfg: StabilityCfg, clips: list, policy: EvalPolicy, seed: int, randomization: RandomizationCfg,
                  where: str, threads: int = 0) -> list[dict[str, object]]:
    """Run every (clip, seed) episode; return the rows."""
    items = _items(cfg, clips, where)
    plan = [(s, i) for s in range(cfg.seeds) for i in items]
    commands = [clips[i].captions[0] if clips[i].captions else "" for _, i in plan]
    if getattr(policy, "needs_text", False) and not all(commands):
        missing = next(clips[i].name for (_, i), c in zip(plan, commands) if not c)
        raise LwbcError(f"{where}: [stability] clip {missing!r} has no caption for the student to follow")
    task = make_free_task(clips, np.array([i for _, i in plan]), seed, randomization, threads, policy=policy)
    try:
        steps = steps_for(cfg.length_s, task.dt_s)
        trace = rollout(task, policy_controller(policy, task, commands), steps)
    finally:
        task.close()
    survived = first_fall_steps(trace.fallen)
    rows: list[dict[str, object]] = []
    for w, (s, i) in enumerate(plan):
        values = stability_values(trace.fallen[w], steps)
        rows += experiment_rows(f"stab:{clips[i].name}#s{s}", clips[i].name, clips[i].name, str(clips[i].difficulty),
                               s, commands[w], int(survived[w]), bool(trace.fallen[w].any()), "", values)
    return rows


__all__ = ["METRICS", "stability_values", "episode_ids", "run_stability"]
