"""A suite's plan: its episodes in a fixed order, their batches, and its perturbations.

Episodes are (clip or command) x seed, seed-major; batch ``k`` of at most ``max_worlds`` episodes
runs with simulator seed ``base_seed + k`` (:mod:`lwbc.eval.runner`), so the plan alone fixes what
every world sees.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from lwbc.errors import LwbcError
from lwbc.eval.suite import SuiteCfg
from lwbc.sim.randomization import TERMS, RandomizationCfg, make_randomization_cfg


@dataclass(frozen=True)
class Episode:
    """One planned episode."""

    episode_id: str
    """Unique within the suite: ``<item>#s<seed>``."""
    item: str
    """The clip name or the command text."""
    clip_index: int
    """Index of the clip it starts from (and, for clip episodes, is scored against)."""
    clip: str
    difficulty: str
    seed: int
    """Seed index (0 .. seeds - 1)."""
    command: str
    """Text command for students (a clip's first caption; '' when the clip has none)."""
    steps: int
    """Planned length in control steps."""


def make_suite_randomization(suite: SuiteCfg) -> RandomizationCfg:
    """The suite's perturbations as a randomisation config (push range scaled by ``push_scale``)."""
    p = suite.perturbations
    disable = tuple(t for t in TERMS if t != "push") if not p.randomization else ()
    if not p.pushes:
        disable += ("push",)
    low, high = RandomizationCfg().push_vel_m_per_s
    mid, half = (low + high) / 2.0, (high - low) / 2.0
    return make_randomization_cfg(enabled=True, scale=p.randomization_scale, disable=disable,
                                  push_vel_m_per_s=(mid - p.push_scale * half, mid + p.push_scale * half),
                                  push_interval_s=p.push_interval_s)


def plan_episodes(suite: SuiteCfg, clips: list, dt_s: float, commands: list[str] | None = None) -> list[Episode]:
    """Every episode of the suite, seed-major, in a fixed order."""
    ep = suite.episodes
    names = [c.name for c in clips]
    where = suite.source_path or suite.name
    suite.check_clips(names)  # every table's clips, before the first episode (not when its experiment starts)

    def clip_index(name: str) -> int:
        if name not in names:
            shown = ", ".join(names[:20]) + (" ..." if len(names) > 20 else "")
            raise LwbcError(f"{where}: clip {name!r} is not in the motion library; clips: {shown}")
        return names.index(name)

    def first_caption(i: int) -> str:
        captions = getattr(clips[i], "captions", ()) or ()
        return str(captions[0]) if len(captions) else ""

    fixed_steps = max(1, int(round(ep.length_s / dt_s))) if ep.length_s > 0 else 0
    if ep.source == "clips":
        if commands:
            raise LwbcError("--commands applies to suites whose [episodes] source is 'commands'; "
                            f"{where} runs clips")
        items = [(names[i], i, first_caption(i)) for i in map(clip_index, ep.clips or names)]
    else:
        texts = list(commands) if commands else list(ep.commands)
        if not texts:
            raise LwbcError(f"{where}: a 'commands' suite needs commands (in [episodes] commands or --commands FILE)")
        start = clip_index(ep.start_clip) if ep.start_clip else 0
        items = [(text, start, text) for text in texts]
    out = []
    for seed in range(ep.seeds):
        for item, i, command in items:
            duration_s = (len(clips[i].joint_pos) - 1) / float(clips[i].fps)
            steps = fixed_steps or max(1, int(math.ceil(duration_s / dt_s - 1e-9)))
            out.append(Episode(f"{item}#s{seed}", item, i, names[i], str(clips[i].difficulty), seed, command, steps))
    return out


def batches(episodes: list[Episode], max_worlds: int) -> list[list[Episode]]:
    """Consecutive batches of at most ``max_worlds`` episodes (batch k gets seed base_seed + k)."""
    return [episodes[i:i + max_worlds] for i in range(0, len(episodes), max_worlds)]


__all__ = ["Episode", "make_suite_randomization", "plan_episodes", "batches"]
