"""Evaluate policies on a suite (``lwbc eval SUITE --policy CKPT [--policy CKPT2]``): run it, write the
result folder, return the headline result.

Result folder (``--out``, default ``eval/<suite name>``):

- ``metrics.csv``: one row per (policy, episode, metric), appended as episodes finish, so an
  interrupted run keeps what it finished and ``--resume`` runs only the rest;
- ``run.json``: what the run is (suite file hash, policy hashes, motions, commands); ``--resume``
  refuses a folder made by a different run;
- ``summary.json``: format version, suite, policies with their checkpoint SHA-256, seeds, package
  versions, and per policy the aggregates with bootstrap 95 % CIs (overall, easy / hard, per
  clip or command), plus paired differences of every further policy against the first; the
  paper experiments' aggregates under ``by_experiment`` (see :func:`summarise`);
- ``artifacts/<policy>/*.npz`` for the latent, interpolation and transitions experiments;
- ``mcap/<policy>/<clip>_seed<k>.mcap`` when the suite sets ``[recording] mcap = true``: one
  rollout per episode, for ``lwbc replay``.
"""

from __future__ import annotations

import hashlib
import json
import logging
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from collections.abc import Callable
from typing import Any

import pandas as pd

from lwbc.errors import LwbcError, choices_message
from lwbc.eval.policies import EvalPolicy, load_eval_policy
from lwbc.eval.provenance import package_versions
from lwbc.eval.results import SUMMARY_FORMAT_VERSION
from lwbc.eval.stats import BOOTSTRAP_SEED, CONFIDENCE, NUM_RESAMPLES, bootstrap_mean_ci, paired_difference
from lwbc.eval.suite import SuiteCfg, load_suite

log = logging.getLogger(__name__)


def read_commands_file(path: str) -> list[str]:
    """Text commands, one per line (blank lines and lines starting with '#' are skipped).

    For a suite with a ``[generalization]`` table the same file is read as its command table
    (``category, expected_clip, text`` per line, :func:`lwbc.eval.generalization.parse_command_table`).
    """
    file = Path(path)
    try:
        lines = file.read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError) as err:
        raise LwbcError(f"{path}: cannot read the commands file ({err})") from err
    commands = [line.strip() for line in lines if line.strip() and not line.strip().startswith("#")]
    if not commands:
        raise LwbcError(f"{path}: the commands file holds no command (one per line)")
    return commands


def _aggregates(rows: pd.DataFrame) -> dict[str, dict[str, Any]]:
    return {metric: bootstrap_mean_ci(group["value"].to_numpy()).to_dict()
            for metric, group in rows.groupby("metric", sort=False)}


def _by_experiment(rows: pd.DataFrame) -> dict[str, dict[str, Any]]:
    """Per experiment: every metric's aggregate, plus ``by_category`` when the experiment has categories."""
    out: dict[str, dict[str, Any]] = {}
    for experiment, group in rows.groupby("experiment", sort=False):
        entry: dict[str, Any] = _aggregates(group)
        categories = group[group["category"] != ""]
        if len(categories):
            entry["by_category"] = {c: _aggregates(g) for c, g in categories.groupby("category", sort=False)}
        out[str(experiment)] = entry
    return out


def _paired(rows: pd.DataFrame, base: str, other: str) -> dict[str, Any]:
    diffs = {}
    for metric in rows["metric"].unique():
        table = rows[rows["metric"] == metric].pivot_table(index="episode", columns="policy", values="value",
                                                           dropna=False)
        if base in table and other in table:
            diffs[metric] = paired_difference(table[other].to_numpy(), table[base].to_numpy()).to_dict()
    return diffs


def failure_counts(track: pd.DataFrame) -> dict[str, Any]:
    """Tracking episodes by how they ended: ``episodes``, ``succeeded`` and per failure reason its count
    and median time (s); per clip the same counts under ``per_item``."""
    if "failure_reason" not in track:
        return {}
    ends = track.drop_duplicates(["policy", "episode"])

    def counts(group: pd.DataFrame) -> dict[str, Any]:
        out: dict[str, Any] = {"episodes": int(len(group)), "succeeded": int((group["failure_reason"] == "").sum())}
        for reason, hit in group[group["failure_reason"] != ""].groupby("failure_reason"):
            when = pd.to_numeric(hit["failure_time_s"], errors="coerce").dropna()
            out[str(reason)] = {"count": int(len(hit)),
                                "median_time_s": float(when.median()) if len(when) else None}
        return out

    return {**counts(ends), "per_item": {str(i): counts(g) for i, g in ends.groupby("item", sort=False)}}


def summarise(rows: pd.DataFrame, policies: list[EvalPolicy]) -> dict[str, Any]:
    """Aggregates per policy and paired differences vs the first policy.

    ``failure_reasons`` (:func:`failure_counts`), ``overall`` / ``by_difficulty`` / ``per_item`` (and a
    comparison's ``difference``) cover the
    tracking episodes ([episodes]); every experiment, tracking included, is also aggregated under
    ``by_experiment[experiment][metric]`` (with ``by_category[category][metric]`` where the
    experiment has categories) and compared under the comparison's ``by_experiment``.
    """
    if "experiment" not in rows:
        rows = rows.assign(experiment="tracking", category="")
    out: dict[str, Any] = {"aggregates": {}, "comparisons": []}
    for policy in policies:
        mine = rows[rows["policy"] == policy.name]
        track = mine[mine["experiment"] == "tracking"]
        out["aggregates"][policy.name] = {
            "failure_reasons": failure_counts(track),
            "overall": _aggregates(track),
            "by_difficulty": {d: _aggregates(g) for d, g in track.groupby("difficulty")},
            "per_item": {item: _aggregates(g) for item, g in track.groupby("item", sort=False)},
            "by_experiment": _by_experiment(mine),
        }
    base = policies[0]
    for other in policies[1:]:
        by_exp = {str(e): _paired(g, base.name, other.name) for e, g in rows.groupby("experiment", sort=False)}
        out["comparisons"].append({"policy": other.name, "baseline": base.name,
                                   "difference": by_exp.get("tracking", {}), "by_experiment": by_exp})
    return out


def _run_identity(suite: SuiteCfg, policies: list[EvalPolicy], motions_id: str, commands: list[str] | None) -> dict:
    text = Path(suite.source_path).read_bytes() if suite.source_path else b""
    return {"suite_sha256": hashlib.sha256(text).hexdigest(),
            "policies": [{"name": p.name, "sha256": p.sha256 or p.source} for p in policies],
            "motions": motions_id, "commands": commands}


def _unique_names(policies: list[EvalPolicy]) -> None:
    seen: dict[str, int] = {}
    for p in policies:
        count = seen.get(p.name, 0)
        seen[p.name] = count + 1
        if count:
            p.name = f"{p.name}_{count + 1}"


def _headline(summary: dict[str, Any]) -> dict[str, Any]:
    """Means per policy for the JSON line: overall, easy / hard and per item."""
    def means(aggs: dict[str, Any]) -> dict[str, Any]:
        return {metric: agg["mean"] for metric, agg in aggs.items()}

    out = {}
    for name, aggs in summary["aggregates"].items():
        overall = {}
        for metric, agg in aggs["overall"].items():
            overall[metric] = agg["mean"]
            overall[f"{metric}_ci"] = [agg["ci_low"], agg["ci_high"]]
        by_exp = {e: {m: a["mean"] for m, a in aggs_e.items() if m != "by_category"}
                  for e, aggs_e in aggs.get("by_experiment", {}).items() if e != "tracking"}
        reasons = {k: v["count"] for k, v in aggs.get("failure_reasons", {}).items() if isinstance(v, dict)
                   and "count" in v}
        out[name] = {"overall": overall, "failure_reasons": reasons, "by_experiment": by_exp,
                     "by_difficulty": {d: means(a) for d, a in aggs["by_difficulty"].items()},
                     "per_item": {i: means(a) for i, a in aggs["per_item"].items()}}
    return out


def check_policy_spec(spec: str) -> None:
    """The cheap part of :func:`load_eval_policy`: a test policy's name, an export's or checkpoint's file."""
    from lwbc.eval.policies import TEST_POLICIES
    from lwbc.policies.checkpoint import resolve_checkpoint

    if spec.startswith("test:"):
        if spec not in TEST_POLICIES:
            raise LwbcError(choices_message("test policy", spec, TEST_POLICIES))
    elif spec.endswith(".onnx"):
        if not Path(spec).is_file():
            raise LwbcError(f"{spec}: ONNX file not found")
    else:
        resolve_checkpoint(spec)


def robot_identity(mjcf: str | None) -> dict[str, Any]:
    """The robot model a run evaluates on: the built-in G1, or an external MJCF (loaded and checked
    now, so a joint mismatch fails before any episode) named by path, model name and SHA-256."""
    from lwbc.robot.g1 import build_g1_model, make_g1_cfg

    if not mjcf:
        return {"model": build_g1_model(make_g1_cfg(visuals=False)).names.split(b"\0", 1)[0].decode(),
                "mjcf": None, "sha256": None}
    from lwbc.robot.external import mjcf_sha256

    path = Path(mjcf).resolve()
    model = build_g1_model(make_g1_cfg(mjcf=str(path)))
    return {"model": model.names.split(b"\0", 1)[0].decode(), "mjcf": str(path), "sha256": mjcf_sha256(path),
            "physics_hz": round(1.0 / float(model.opt.timestep), 6), "total_mass_kg": round(float(model.body_mass.sum()), 4)}


def build_summary(cfg: SuiteCfg, identity: dict[str, Any], policies: list[EvalPolicy], motions_id: str,
                  robot: dict[str, Any], num_episodes: int, rows: pd.DataFrame) -> dict[str, Any]:
    """The ``summary.json`` of a finished run: what ran (suite, policies, motions, robot, seeds,
    bootstrap settings, package versions) and :func:`summarise` of its rows."""
    return {"format_version": SUMMARY_FORMAT_VERSION,
            "suite": {"name": cfg.name, "path": cfg.source_path, "sha256": identity["suite_sha256"],
                      "config": asdict(cfg)},
            "policies": [{"name": p.name, "kind": p.kind, "source": p.source, "sha256": p.sha256,
                          "text_encoder": p.text_encoder} for p in policies],
            "motions": motions_id, "robot": robot,
            "seeds": {"seeds": cfg.episodes.seeds, "base_seed": cfg.episodes.base_seed,
                      "bootstrap_seed": BOOTSTRAP_SEED},
            "bootstrap": {"resamples": NUM_RESAMPLES, "confidence": CONFIDENCE, "unit": "episode"},
            "package_versions": package_versions(),
            "episodes_per_policy": num_episodes,
            **summarise(rows, policies)}


@dataclass(frozen=True)
class _RunPlan:
    """What the up-front checks of :func:`evaluate_suite` found."""

    cfg: SuiteCfg
    robot: dict[str, Any]
    command_list: list[str] | None
    command_table: tuple[tuple[str, str, str], ...] | None
    episode_commands: list[str] | None
    """The commands of command episodes (a ``[generalization]`` table takes the file instead)."""
    out_dir: Path
    clips: list
    motions_id: str
    num_episodes: int


def _check_run(suite: str, policies: list[str], out: str | None, commands: str | None, motions: str,
               resume: bool, mjcf: str | None, ray: str | None, seeds: int | None = None) -> _RunPlan:
    """Every cheap check of a run, in the order a user's mistakes are reported (suite, policy paths,
    commands, Ray, outputs, clips), before any policy loads or any file is written."""
    from lwbc.eval.planning import plan_episodes
    from lwbc.outputs import check_output_dir
    from lwbc.robot.g1 import make_g1_cfg
    from lwbc.train.run import resolve_motions

    cfg = load_suite(suite)
    if seeds is not None:  # more episodes per clip without copying the suite file; recorded in summary.json
        if seeds < 1:
            raise LwbcError(f"--seeds must be at least 1, got {seeds}")
        cfg = replace(cfg, episodes=replace(cfg.episodes, seeds=int(seeds)))
    if not policies:
        raise LwbcError("give at least one --policy (a checkpoint, an .onnx export, or test:reference / test:stand / "
                        "test:kinematic)")
    robot = robot_identity(mjcf)
    for spec in policies:  # a typo in a path is named at once; the (slow) loading comes after every check
        check_policy_spec(spec)
    command_list = read_commands_file(commands) if commands else None
    command_table = None
    if commands and cfg.generalization is not None:
        from lwbc.eval.generalization import parse_command_table

        command_table = parse_command_table(Path(commands).read_text(encoding="utf-8"), commands)
    # a [generalization] table takes the file; clip episodes take no commands
    episode_commands = command_list if cfg.episodes.source == "commands" or command_table is None else None
    if ray is not None:  # fail on a missing Ray or an unreachable address before any file is written
        from lwbc.eval.distributed import check_address, import_ray, is_loopback

        import_ray(local=is_loopback(ray or None))
        if ray:
            check_address(ray)
    out_dir = check_output_dir(Path(out) if out else Path("eval") / cfg.name, "--out",
                               inputs=[suite, commands, *policies, *motions.split(",")])
    if (out_dir / "metrics.csv").exists() and not resume:
        raise LwbcError(f"{out_dir} already holds results; pass --resume to finish them or choose another --out")
    clips, motions_id = resolve_motions(motions)
    num_episodes = len(plan_episodes(cfg, clips, 1.0 / make_g1_cfg().control_hz, episode_commands))
    if cfg.generalization is not None:  # its expected clips, before any policy loads or episode runs
        from lwbc.eval.generalization import check_command_table

        check_command_table(command_table or cfg.generalization.commands, [c.name for c in clips],
                            commands if command_table else cfg.source_path or cfg.name)
    return _RunPlan(cfg, robot, command_list, command_table, episode_commands, out_dir, clips, motions_id,
                    num_episodes)


def evaluate_suite(suite: str, policies: list[str], out: str | None = None, commands: str | None = None,
                   motions: str = "builtin", resume: bool = False, threads: int = 0,
                   finish: Callable[[Path], dict[str, Any]] | None = None, mjcf: str | None = None,
                   ray: str | None = None, ray_workers: int | None = None,
                   seeds: int | None = None) -> tuple[dict[str, Any], dict[str, Any]]:
    """Run ``suite`` for every ``--policy``, write the result folder; returns the headline result
    (what ``lwbc eval --json`` prints) and the summary written to ``summary.json``.

    ``ray`` runs the units on a Ray cluster (:mod:`lwbc.eval.distributed`): '' starts a local one,
    ``auto`` or ``HOST:PORT`` joins one; ``ray_workers`` caps its workers (default one per CPU). The
    result folder is the same as a local run's; the printed result adds ``ray`` (workers, retries).

    ``mjcf`` evaluates every policy on that external G1 model instead of the built-in one (sim2sim,
    :mod:`lwbc.robot.external`); ``summary.json`` and the printed result name it under ``robot``.

    ``seeds`` replaces the suite's seeds per item (episodes per clip or command).

    ``finish`` runs on the written folder before the result is returned (the command line builds
    ``report.md`` with it, a later stage than this one); what it returns joins the result.

    Every cheap check runs first, in the order a user's mistakes are reported (:func:`_check_run`),
    before any policy loads or any file is written."""
    from lwbc.eval.runner import run_suite

    plan = _check_run(suite, policies, out, commands, motions, resume, mjcf, ray, seeds)
    cfg, robot, out_dir = plan.cfg, plan.robot, plan.out_dir
    loaded = [load_eval_policy(spec) for spec in policies]  # a student loads its text encoder: seconds
    _unique_names(loaded)
    for policy in loaded:
        policy.robot_mjcf = robot["mjcf"] or ""
    identity = _run_identity(cfg, loaded, plan.motions_id, plan.command_list)
    if robot["mjcf"]:
        identity["robot_sha256"] = robot["sha256"]  # a resume must stay on the same model
    if seeds is not None:
        identity["seeds"] = cfg.episodes.seeds  # a resume must keep the episodes it planned
    run_file = out_dir / "run.json"
    if resume and run_file.is_file() and json.loads(run_file.read_text()) != identity:
        raise LwbcError(f"{out_dir} holds a different run (suite, policies, motions or commands differ); "
                        "--resume needs the same arguments, or choose another --out")
    executor = None
    if ray is not None:  # joined (and every node checked) before anything is written
        from lwbc.eval.distributed import RayExecutor

        executor = RayExecutor(ray or None, ray_workers)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        run_file.write_text(json.dumps(identity, indent=2))
        rows = run_suite(cfg, plan.clips, loaded, out_dir, resume, plan.episode_commands, threads, plan.command_table,
                         executor)
    except KeyboardInterrupt:
        log.warning(f"interrupted: finished episodes are kept in {out_dir / 'metrics.csv'}; rerun with --resume "
                    "to finish the rest")
        raise
    finally:
        if executor is not None:
            executor.close()
    summary = build_summary(cfg, identity, loaded, plan.motions_id, robot, plan.num_episodes, rows)
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    result = {"suite": cfg.name, "out": str(out_dir), "episodes": plan.num_episodes, "robot": robot,
              "policies": _headline(summary)}
    if executor is not None:
        result["ray"] = executor.report()
    if finish is not None:
        result.update(finish(out_dir))
    return result, summary


__all__ = ["SUMMARY_FORMAT_VERSION", "read_commands_file", "failure_counts", "summarise", "check_policy_spec",
           "robot_identity", "build_summary", "evaluate_suite"]
