"""``lwbc training-report progress``: a teacher run's learning curve against CPU-hours and its
success-rule progress, from the run folder and ``lwbc eval tracking`` results of its snapshots.

Each evaluation folder holds the tracking suite run on a teacher checkpoint exported from the
run at some iteration (the checkpoint's ``train_config.iteration``); the page lists them in order
with the CPU time the run had used by then (the history's ``cpu_s_total``, summed over resumes
and warm starts), so a reader sees how success grows with compute, not with wall-clock time.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from lwbc.analysis.training_report import _save, _smoothed, failures_cell, read_run, read_summary
from lwbc.errors import LwbcError

PROGRESS_CURVES = (
    ("Episode/length_s", "finished-episode length (s)"),
    ("Reward/body_pos", "relative body tracking (per step)"),
    ("Policy/mean_std", "action noise std (raw units)"),
    ("terminations", "terminations per world-step"),
)


def cpu_hours(history: list[dict]) -> np.ndarray:
    """CPU-hours used by the end of each iteration (``cpu_s_total``; iterations before it was
    recorded count their wall-clock collect + update time, which on one core equals CPU time)."""
    out, total = [], 0.0
    for row in history:
        total = float(row["cpu_s_total"]) if "cpu_s_total" in row else total + row.get("collect_s", 0.0) + \
            row.get("learn_s", 0.0)
        out.append(total / 3600.0)
    return np.array(out)


def _terminations(row: dict) -> float:
    values = [v for k, v in row.items() if k.startswith("Termination/") and not k.endswith("sim_failure")]
    return float(sum(values)) if values else float("nan")


def plot_progress_curve(history: list[dict], png: str | Path, smooth: int = 20) -> Path:
    """Four panels of a run against CPU-hours (see :data:`PROGRESS_CURVES`)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not history:
        raise LwbcError("the run has no iterations yet")
    x = cpu_hours(history)
    fig, axes = plt.subplots(2, 2, figsize=(10, 6), sharex=True)
    for ax, (key, label) in zip(axes.flat, PROGRESS_CURVES):
        y = [_terminations(h) if key == "terminations" else h.get(key, np.nan) for h in history]
        _smoothed(ax, x, np.array(y, dtype=float), smooth, "C0")
        ax.set_title(label, fontsize=10)
        ax.grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("CPU-hours")
    return _save(fig, png)


def snapshot_row(eval_dir: str | Path, history: list[dict], steps_per_iteration: int) -> dict[str, Any]:
    """One progress row: the evaluated checkpoint's iteration, the run's CPU-hours and env steps by
    then, and the success-rule figures of the first non-test policy of the evaluation."""
    from lwbc.policies.checkpoint import read_checkpoint

    summary = read_summary(eval_dir)
    policies = [p for p in summary.get("policies", []) if not str(p.get("name", "")).startswith("test:")]
    if not policies:
        raise LwbcError(f"{eval_dir}: the evaluation holds no trained policy")
    meta, _ = read_checkpoint(policies[0]["source"])
    iteration = int(meta.get("train_config", {}).get("iteration", -1))
    rows = [h for h in history if h["iteration"] <= iteration]
    if not rows or rows[-1]["iteration"] != iteration:
        newest = history[-1]["iteration"] if history else 0
        raise LwbcError(f"{eval_dir}: its checkpoint (iteration {iteration}) is not from this run "
                        f"(the run's history covers iterations {history[0]['iteration'] if history else 0}-{newest})")
    agg = summary["aggregates"][policies[0]["name"]]
    by = agg.get("by_difficulty", {})
    return {"iteration": iteration, "cpu_h": float(cpu_hours(rows)[-1]), "env_steps": iteration * steps_per_iteration,
            "success": agg["overall"]["success"]["mean"],
            "success_easy": by.get("easy", {}).get("success", {}).get("mean", float("nan")),
            "success_hard": by.get("hard", {}).get("success", {}).get("mean", float("nan")),
            "quality": agg["overall"]["motion_quality"]["mean"],
            "motions": Path(str(summary.get("motions", ""))).name or "?",
            "episodes": int(agg["overall"]["success"].get("n", 0)),
            "failures": failures_cell({k: v for k, v in agg.get("failure_reasons", {}).items()
                                       if isinstance(v, dict) and "count" in v})}


def _saved_rows(path: Path) -> list[dict[str, Any]]:
    """The rows an earlier ``progress.json`` kept (none when there is no such file)."""
    if not path.is_file():
        return []
    try:
        rows = json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise LwbcError(f"{path}: not a progress file written by lwbc training-report ({err})") from None
    if not isinstance(rows, list) or not all(isinstance(r, dict) and "iteration" in r for r in rows):
        raise LwbcError(f"{path}: not a progress file written by lwbc training-report (a list of rows)")
    return rows


def merge_progress_rows(saved: list[dict[str, Any]], new: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The page's rows: those already on it (their evaluation folders need not exist any more) and the
    new ones, a new row replacing a saved one of the same iteration, library and number of episodes
    (an evaluation with more seeds per clip adds a row beside the smaller one); by iteration."""
    def key(r: dict[str, Any]) -> tuple[int, str, int]:
        return int(r["iteration"]), str(r.get("motions", "?")), int(r.get("episodes", 0))

    keyed = {key(r): r for r in saved}
    keyed.update({key(r): r for r in new})
    return sorted(keyed.values(), key=key)


def write_progress_page(run_dir: str | Path, eval_dirs: list[str], out_dir: str | Path) -> Path:
    """``progress.md`` and ``progress_curve.png`` in ``out_dir``; the rows of an earlier page there
    (its ``progress.json``) are kept, so snapshots evaluated in earlier sessions stay on it."""
    run = read_run(run_dir)
    config = run["config"]
    steps_per_iteration = int(config["num_steps_per_env"]) * int(config["task"]["num_envs"])
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    plot_progress_curve(run["history"], out / "progress_curve.png")
    rows = merge_progress_rows(_saved_rows(out / "progress.json"),
                               [snapshot_row(d, run["history"], steps_per_iteration) for d in eval_dirs])
    last = run["history"][-1]
    lines = [f"# Teacher run in progress: {Path(run_dir).name}", "",
             f"- preset `{config['task'].get('preset', 'paper')}`, {config['task']['num_envs']} worlds x "
             f"{config['num_steps_per_env']} steps per iteration, seed {config['task']['seed']}",
             f"- newest state: iteration {run['iteration']}, {float(cpu_hours(run['history'])[-1]):.2f} CPU-hours, "
             f"{run['iteration'] * steps_per_iteration / 1e6:.1f} M env steps (iteration count and CPU time "
             "include the runs it was warm-started from)",
             f"- warm-started from: {', '.join(p['checkpoint'] for p in run['parents']) or 'nothing'}",
             f"- last iteration: episode length {last.get('Episode/length_s', float('nan')):.2f} s, "
             f"action std {last.get('Policy/mean_std', float('nan')):.2f}", "",
             "![learning curve against CPU-hours](progress_curve.png)", "",
             "Success-rule progress (`lwbc eval tracking` on a checkpoint exported from the run's state):", "",
             "| iteration | CPU-hours | env steps | evaluated on (episodes) | success | easy | hard | "
             "paper motion quality | failures |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['iteration']} | {r['cpu_h']:.2f} | {r['env_steps'] / 1e6:.1f} M | "
                     f"{r.get('motions', '?')} ({r.get('episodes', '?')}) | {100 * r['success']:.1f} % | {100 * r['success_easy']:.1f} % | {100 * r['success_hard']:.1f} % | "
                     f"{r['quality']:.3f} | {r['failures']} |")
    page = out / "progress.md"
    page.write_text("\n".join(lines) + "\n")
    (out / "progress.json").write_text(json.dumps(rows, indent=2) + "\n")
    return page
