"""Dispatch from a suite's experiment tables to the paper experiments; rows and artifacts per policy.

For every policy the experiments run in :data:`~lwbc.eval.suite.EXPERIMENT_TABLES` order, each as
one batch of worlds whose simulator seed is ``[episodes] base_seed + SEED_OFFSET[experiment]``
(fixed by the suite, so the same suite gives identical numbers). An experiment is all-or-nothing
per policy: its rows are appended to ``metrics.csv`` when it finishes, with ``experiment`` and
``category`` columns, and its artifacts (``artifacts/<policy>/latents.npz``, ``interpolation.npz``,
``transitions.npz``) are written at the same time. ``--resume`` skips an experiment whose every
planned (episode, metric) row is present (and whose artifact exists); any other is rerun whole,
deterministically, and only its missing rows are written.

The text-only experiments (generalisation, training captions, transitions, the interpolation endpoints) also write
command fidelity rows (``command_fidelity``, ``command_fidelity_pass``; generalisation adds
``fidelity_<check>`` per check of the command's family): :mod:`lwbc.eval.command_fidelity`.

Experiments that follow text (generalisation, commands, interpolation, latent, transitions) are skipped for
teachers and test policies, the latent experiment also for MLP students (no latent); stability
runs for every policy. ``[perturbations]`` applies to an experiment whose table sets
``perturbed = true`` (stability by default); the others run unperturbed. Experiment episodes are
not recorded to MCAP (``[recording]`` covers the clip / command episodes); their timelines are in
the artifacts.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from pathlib import Path

import pandas as pd

from lwbc.eval import commands as caption_commands
from lwbc.eval import generalization, interpolation, latent, stability, transitions
from lwbc.eval.drive import StudentAdapter, no_perturbations
from lwbc.eval.policies import EvalPolicy, StudentEval
from lwbc.eval.suite import EXPERIMENT_TABLES, SuiteCfg

log = logging.getLogger(__name__)

SEED_OFFSET: dict[str, int] = {"generalization": 1000, "interpolation": 2000, "latent": 3000,
                               "transitions": 4000, "stability": 5000, "commands": 6000}
ARTIFACT: dict[str, str] = {"interpolation": "interpolation.npz", "latent": "latents.npz",
                            "transitions": "transitions.npz"}


def applies(experiment: str, policy: EvalPolicy) -> bool:
    """Whether ``experiment`` runs for ``policy``."""
    if experiment == "stability":
        return True
    if experiment == "commands" and policy.source.startswith("test:"):
        return True  # the test controllers act on the caption's clip: the experiment's own regression tests
    if not isinstance(policy, StudentEval):
        return False
    return experiment != "latent" or policy.kind == "cvae"


def planned_rows(suite: SuiteCfg, experiment: str, clips: list, policy: EvalPolicy,
                 commands: tuple[tuple[str, str, str], ...] | None = None) -> set[tuple[str, str]]:
    """Every (episode id, metric) the experiment writes for ``policy``."""
    cfg, where = getattr(suite, experiment), suite.source_path or suite.name
    if experiment == "generalization":
        return generalization.planned_metrics(cfg, [c.name for c in clips], commands)
    if experiment == "commands":
        return caption_commands.planned_metrics(cfg, clips, where)
    if experiment == "interpolation":
        return interpolation.planned_metrics(cfg, StudentAdapter(policy).can_blend_latent)
    if experiment == "latent":
        return {(e, m) for e, text in zip(latent.episode_ids(cfg), [t for _, t in cfg.commands] * cfg.seeds)
                for m in latent.metrics_of(cfg, text)}
    if experiment == "transitions":
        return {(e, m) for e in transitions.episode_ids(cfg) for m in transitions.METRICS}
    return {(e, m) for e in stability.episode_ids(cfg, clips, where) for m in stability.METRICS}


def _runner(suite: SuiteCfg, experiment: str, clips: list, policy: EvalPolicy, artifact_dir: Path, threads: int,
            commands: tuple[tuple[str, str, str], ...] | None) -> Callable[[], list[dict[str, object]]]:
    from lwbc.eval.planning import make_suite_randomization

    cfg, where = getattr(suite, experiment), suite.source_path or suite.name
    rand = make_suite_randomization(suite) if cfg.perturbed else no_perturbations()
    seed = suite.episodes.base_seed + SEED_OFFSET[experiment]
    calls: dict[str, Callable[[], list[dict[str, object]]]] = {
        "generalization": lambda: generalization.run_generalization(cfg, clips, policy, seed, rand, where, threads,
                                                                    commands),
        "commands": lambda: caption_commands.run_commands(cfg, clips, policy, seed, rand, where, threads),
        "interpolation": lambda: interpolation.run_interpolation(cfg, clips, policy, seed, rand, artifact_dir,
                                                                 threads),
        "latent": lambda: latent.run_latent(cfg, clips, policy, seed, rand, artifact_dir, where, threads),
        "transitions": lambda: transitions.run_transitions(cfg, clips, policy, seed, rand, artifact_dir, threads),
        "stability": lambda: stability.run_stability(cfg, clips, policy, seed, rand, where, threads),
    }
    return calls[experiment]


def pending_experiments(suite: SuiteCfg, clips: list, policies: list[EvalPolicy], out_dir: Path,
                        have: set[tuple[str, str, str]],
                        commands: tuple[tuple[str, str, str], ...] | None = None) -> list[tuple[int, str]]:
    """(policy index, experiment) of every experiment still to run, in the order they are written.

    ``have`` holds the (policy, episode, metric) rows already in ``metrics.csv``; an experiment is
    done when every planned row is there and its artifact exists (experiments' episode ids carry
    the experiment's prefix, so one experiment's rows never complete another's)."""
    from lwbc.eval.results import file_stem

    out = []
    for p, policy in enumerate(policies):
        artifact_dir = out_dir / "artifacts" / file_stem(policy.name)
        for experiment in EXPERIMENT_TABLES:
            if getattr(suite, experiment) is None or not applies(experiment, policy):
                continue
            planned = planned_rows(suite, experiment, clips, policy, commands)
            artifact = ARTIFACT.get(experiment)
            if all((policy.name, e, m) in have for e, m in planned) and (
                    artifact is None or (artifact_dir / artifact).is_file()):
                continue
            out.append((p, experiment))
    return out


def experiment_rows(suite: SuiteCfg, experiment: str, clips: list, policy: EvalPolicy, artifact_dir: Path,
                    threads: int = 0, commands: tuple[tuple[str, str, str], ...] | None = None) -> list[dict[str, object]]:
    """Run one experiment for one policy: its rows (artifacts written to ``artifact_dir``)."""
    return _runner(suite, experiment, clips, policy, artifact_dir, threads, commands)()


def experiment_csv(rows: list[dict[str, object]], policy_name: str, experiment: str,
                   have: set[tuple[str, str, str]], columns: tuple[str, ...]) -> str:
    """The ``metrics.csv`` lines of an experiment's rows not yet in ``have`` ('' when none), as appended."""
    # an experiment row has no failure reason: written '' as a tracking success's is, so a resumed run,
    # which rewrites the file from what it reads, gives the same bytes as an uninterrupted one
    fresh = [{"failure_reason": "", **r, "policy": policy_name, "experiment": experiment} for r in rows
             if (policy_name, r["episode"], r["metric"]) not in have]
    if not fresh:
        return ""
    return pd.DataFrame(fresh, columns=list(columns)).to_csv(header=False, index=False, na_rep="nan")


def run_experiments(suite: SuiteCfg, clips: list, policies: list[EvalPolicy], out_dir: Path, done: pd.DataFrame,
                    columns: tuple[str, ...], threads: int = 0,
                    commands: tuple[tuple[str, str, str], ...] | None = None) -> None:
    """Run the suite's experiment tables for every policy, appending rows to ``out_dir/metrics.csv``."""
    from lwbc.eval.results import append_csv, file_stem

    csv_path = out_dir / "metrics.csv"
    have = set(zip(done["policy"], done["episode"], done["metric"])) if len(done) else set()
    for p, experiment in pending_experiments(suite, clips, policies, out_dir, have, commands):
        policy = policies[p]
        log.info(f"eval {suite.name}: {experiment} for {policy.name}")
        rows = experiment_rows(suite, experiment, clips, policy, out_dir / "artifacts" / file_stem(policy.name),
                               threads, commands)
        text = experiment_csv(rows, policy.name, experiment, have, columns)
        if text:
            append_csv(csv_path, text)
        have |= {(policy.name, r["episode"], r["metric"]) for r in rows}


__all__ = ["SEED_OFFSET", "ARTIFACT", "applies", "planned_rows", "pending_experiments", "experiment_rows",
           "experiment_csv", "run_experiments"]
