"""Latent means of a CVAE student collected over a ``commands`` suite, for ``lwbc tsne``.

The student follows every command of the suite (default: :data:`lwbc.eval.latent.DEFAULT_COMMANDS`,
the nine commands of four categories of the paper's figure) through the suite runner's episode
loop (:func:`lwbc.eval.runner.run_batch`); every control step's latent mean is kept with its
command and time.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from lwbc.errors import LwbcError
from lwbc.eval.latent import DEFAULT_COMMANDS, Latents, command_category, mirror_indices
from lwbc.eval.planning import batches, plan_episodes
from lwbc.eval.policies import EvalPolicy, load_eval_policy
from lwbc.eval.runner import run_batch
from lwbc.eval.suite import load_suite, parse_suite
from lwbc.robot.g1 import make_g1_cfg
from lwbc.train.run import resolve_motions


def collect_latents(policy: str, suite: str | None = None, motions: str = "builtin", threads: int = 0) -> Latents:
    """Roll a CVAE student out on a ``commands`` suite (default: :data:`DEFAULT_COMMANDS`); keep every mean."""
    if suite is None:
        listed = ", ".join(f'"{c}"' for c, _ in DEFAULT_COMMANDS)
        cfg = parse_suite(f'format_version = 1\nname = "tsne"\n[episodes]\nsource = "commands"\nlength_s = 4.0\n'
                          f'commands = [{listed}]\n[perturbations]\nrandomization = false\npushes = false\n'
                          '[metrics]\nnames = ["success"]\n', "<default t-SNE commands>")
    else:
        cfg = load_suite(suite)
    if cfg.episodes.source != "commands":
        raise LwbcError(f"{cfg.source_path or cfg.name}: t-SNE needs a suite whose [episodes] source is "
                        "'commands' (the student follows text commands)")
    inner = load_eval_policy(policy)
    if inner.kind != "cvae":
        raise LwbcError(f"{policy}: a {inner.kind} policy has no latent space; t-SNE needs a CVAE student")
    clips, _ = resolve_motions(motions)
    commands = list(cfg.episodes.commands)
    known = dict(DEFAULT_COMMANDS)
    categories = [known.get(c) or command_category(c) for c in commands]

    class _Tap(EvalPolicy):
        """Delegates to the student and keeps the latent mean behind every step's targets."""

        needs_text, kind = True, "cvae"

        def start(self, task: Any, texts: list[str]) -> None:
            inner.start(task, texts)
            self.steps: list[np.ndarray] = []

        def targets(self, task: Any) -> np.ndarray:
            out = inner.targets(task)
            self.steps.append(np.array(inner.latent(), np.float64))
            return out

    tap = _Tap(inner.name, inner.source, inner.sha256)
    dt_s = 1.0 / make_g1_cfg().control_hz
    mu, idx, time_s = [], [], []
    for k, batch in enumerate(batches(plan_episodes(cfg, clips, dt_s), cfg.episodes.max_worlds)):
        ended = {e.episode_id: steps for e, steps, _, _ in run_batch(cfg, clips, tap, batch,
                                                                     cfg.episodes.base_seed + k, threads)}
        trace = np.stack(tap.steps, axis=1)  # (worlds, T, Z)
        for w, episode in enumerate(batch):
            n = ended[episode.episode_id]
            mu.append(trace[w, :n])
            idx.append(np.full(n, commands.index(episode.command)))
            time_s.append(np.arange(n) * dt_s)
    return Latents(np.concatenate(mu), np.concatenate(idx), np.concatenate(time_s), commands, categories,
                   mirror_indices(commands))


__all__ = ["collect_latents"]
