"""Training reports from saved runs: learning curves, configuration and the tracking evaluation.

Everything is rebuilt from files: a run folder's newest training state (its per-iteration
history, configuration and warm-start lineage) and an ``lwbc eval tracking`` result folder.
``lwbc training-report teacher|students`` writes ``reports/teacher/`` and ``reports/students/``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import torch

from lwbc.errors import LwbcError
from lwbc.train.states import latest_state, unpack_history

CURVE_KEYS = (
    ("Reward/keypoint_tracking", "keypoint tracking (per step)"),
    ("Reward/joint_tracking", "joint tracking (per step)"),
    ("Episode/length_s", "finished-episode length (s)"),
    ("Reward/termination", "terminations per world-step"),
)
STUDENT_CURVE_KEYS = (
    ("action_mse", "imitation loss (squared action error, raw units)"),
    ("action_err_rad", "RMS action error to the teacher (rad)"),
    ("kl", "KL(q(z | o, v) || N(0, I)) (CVAE)"),
    ("terminated", "terminations per world-step"),
)
TRACKING_METRICS = (("success", "success (README rule)", "{:.1%}"),
                    ("motion_quality", "paper motion quality", "{:.3f}"),
                    ("motion_quality_joint", "its joint kernel", "{:.3f}"),
                    ("keypoint_error_mm", "keypoint error (mm)", "{:.0f}"),
                    ("root_keypoint_error_mm", "root-relative keypoint error (mm)", "{:.0f}"),
                    ("root_pos_error_m", "root position error (m)", "{:.2f}"),
                    ("root_yaw_error_deg", "heading error (deg)", "{:.1f}"),
                    ("contact_agreement", "contact agreement", "{:.0%}"),
                    ("joint_error_rad", "joint error (rad)", "{:.3f}"),
                    ("wrist_joint_error_rad", "wrist joint error (rad)", "{:.3f}"))
"""Columns of the tracking tables (a metric an older evaluation lacks shows n/a), then ``failures``."""


def failures_cell(counts: dict[str, Any] | None) -> str:
    """``reason count`` pairs of a ``summary.json`` ``failure_reasons`` entry ("none" / "n/a")."""
    if not counts:
        return "n/a"
    parts = [f"{reason} {entry['count']}" for reason, entry in sorted(counts.items())
             if isinstance(entry, dict) and "count" in entry]
    return ", ".join(parts) or "none"


def read_run(run_dir: str | Path) -> dict[str, Any]:
    """The newest training state of a teacher or student run folder, as plain data
    (``encoder``: the student's text encoder ``{"id", "dim"}``, None for the teacher)."""
    path = latest_state(run_dir)
    if path is None:
        raise LwbcError(f"{run_dir}: no training run here (missing checkpoints/latest.txt)")
    try:
        state = torch.load(path, weights_only=True)
    except Exception as error:
        raise LwbcError(f"{path}: not a readable training state ({error})") from None
    return {"path": path, "format": state.get("format"), "iteration": int(state["iteration"]),
            "history": unpack_history(state), "config": json.loads(state["config_json"]),
            "parents": json.loads(state.get("parents_json", "[]")),
            "encoder": json.loads(state.get("encoder_json", "null")), "motions": str(state.get("motions", ""))}


def read_training_history(run_dir: str | Path) -> tuple[list[dict], dict]:
    """Per-iteration history and configuration of a run, from its latest checkpoint."""
    run = read_run(run_dir)
    return run["history"], run["config"]


def compute_time_s(history: list[dict]) -> float:
    """Wall-clock seconds spent collecting and learning over a run's iterations."""
    return float(sum(h.get("collect_s", 0.0) + h.get("learn_s", 0.0) for h in history))


def _smoothed(ax: Any, x: np.ndarray, y: np.ndarray, smooth: int, color: str, label: str | None = None) -> None:
    ax.plot(x, y, color=color, lw=0.6, alpha=0.3)
    if len(y) >= smooth:
        kernel = np.ones(smooth) / smooth
        ax.plot(x[smooth - 1:], np.convolve(np.nan_to_num(y), kernel, mode="valid"), color=color, lw=1.5,
                label=label)


def plot_learning_curve(history: list[dict], png: str | Path, smooth: int = 20,
                        marks: tuple[int, ...] = ()) -> Path:
    """Four panels (tracking rewards, episode length, termination rate) against iterations;
    ``marks`` draws a vertical line at each iteration where the PPO settings changed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not history:
        raise LwbcError("the run has no iterations yet")
    it = np.array([h["iteration"] for h in history])
    fig, axes = plt.subplots(2, 2, figsize=(10, 6), sharex=True)
    for ax, (key, label) in zip(axes.flat, CURVE_KEYS):
        _smoothed(ax, it, np.array([h.get(key, np.nan) for h in history], dtype=float), smooth, "C0")
        for mark in marks:
            ax.axvline(mark, color="C3", lw=0.8, ls="--")
        ax.set_title(label, fontsize=10)
        ax.grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("PPO iteration")
    return _save(fig, png)


def plot_student_curves(runs: dict[str, list[dict]], png: str | Path, smooth: int = 10) -> Path:
    """DAgger curves of several students on shared axes (one colour per student)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(10, 6), sharex=True)
    for i, (name, history) in enumerate(runs.items()):
        it = np.array([h["iteration"] for h in history])
        for ax, (key, _) in zip(axes.flat, STUDENT_CURVE_KEYS):
            _smoothed(ax, it, np.array([h.get(key, np.nan) for h in history], dtype=float), smooth, f"C{i}", name)
    for ax, (_, label) in zip(axes.flat, STUDENT_CURVE_KEYS):
        ax.set_title(label, fontsize=10)
        ax.grid(alpha=0.3)
    axes[0, 0].set_yscale("log")
    if axes[0, 0].get_legend_handles_labels()[0]:  # students read from checkpoints alone draw no curve
        axes[0, 0].legend()
    for ax in axes[1]:
        ax.set_xlabel("DAgger iteration")
    return _save(fig, png)


def _save(fig: Any, png: str | Path) -> Path:
    import matplotlib.pyplot as plt

    fig.tight_layout()
    png = Path(png)
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=110)
    plt.close(fig)
    return png


def read_summary(eval_dir: str | Path) -> dict[str, Any]:
    """``summary.json`` of an ``lwbc eval`` result folder."""
    path = Path(eval_dir) / "summary.json"
    if not path.is_file():
        raise LwbcError(f"{eval_dir}: not an lwbc eval result folder (no summary.json)")
    return json.loads(path.read_text())


def tracking_table(summary: dict, policy: str) -> str:
    """Markdown table of a tracking evaluation (overall and per difficulty) from ``summary.json``."""
    if policy not in summary["aggregates"]:
        raise LwbcError(f"policy {policy!r} is not in the evaluation; it has {', '.join(summary['aggregates'])}")
    aggregates = summary["aggregates"][policy]
    rows = [("overall", aggregates["overall"])]
    rows += [(name, values) for name, values in sorted(aggregates.get("by_difficulty", {}).items())]
    lines = ["| clips | " + " | ".join(label for _, label, _ in TRACKING_METRICS) + " |",
             "|---" * (len(TRACKING_METRICS) + 1) + "|"]
    for name, values in rows:
        lines.append(f"| {name} | " + " | ".join(_cell(values.get(key), fmt) for key, _, fmt in TRACKING_METRICS)
                     + " |")
    lines.append("\nFailures (all clips): " + failures_cell(aggregates.get("failure_reasons")))
    return "\n".join(lines) + "\n"


def comparison_table(summary: dict, policies: list[str], group: str = "overall") -> str:
    """One row per policy of the tracking metrics (``group``: overall, easy or hard)."""
    lines = ["| policy | " + " | ".join(label for _, label, _ in TRACKING_METRICS) + " | failures |",
             "|---" * (len(TRACKING_METRICS) + 2) + "|"]
    for policy in policies:
        aggregates = summary["aggregates"][policy]
        values = aggregates["overall"] if group == "overall" else aggregates.get("by_difficulty", {}).get(group, {})
        failures = failures_cell(aggregates.get("failure_reasons")) if group == "overall" else "see overall"
        lines.append(f"| {policy} | " + " | ".join(_cell(values.get(key), fmt) for key, _, fmt in TRACKING_METRICS)
                     + f" | {failures} |")
    return "\n".join(lines) + "\n"


def per_clip_success(summary: dict, policies: list[str]) -> str:
    """Markdown table: success rate, paper motion quality and failures of every clip, three columns per policy."""
    items = sorted(summary["aggregates"][policies[0]].get("per_item", {}))
    head = "| clip | " + " | ".join(f"{p} success | {p} paper quality | {p} failures" for p in policies) + " |"
    lines = [head, "|---" * (1 + 3 * len(policies)) + "|"]
    for item in items:
        cells = []
        for p in policies:
            values = summary["aggregates"][p]["per_item"].get(item, {})
            reasons = summary["aggregates"][p].get("failure_reasons", {}).get("per_item", {}).get(item)
            cells += [_plain(values.get("success"), "{:.0%}"), _plain(values.get("motion_quality"), "{:.3f}"),
                      failures_cell(reasons)]
        lines.append(f"| {item} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _cell(entry: Any, fmt: str) -> str:
    if isinstance(entry, dict):
        return f"{fmt.format(entry['mean'])} [{fmt.format(entry['ci_low'])}, {fmt.format(entry['ci_high'])}]"
    return "n/a"


def _plain(entry: Any, fmt: str) -> str:
    if isinstance(entry, dict):
        entry = entry.get("mean")
    return "n/a" if entry is None else fmt.format(entry)


def window_means(history: list[dict], keys: list[str], first: int = 50) -> list[tuple[str, float, float]]:
    """(key, mean of the first ``first`` iterations, mean of the last ``first``) per key."""
    def mean(rows: list[dict], key: str) -> float:
        values = [r[key] for r in rows if key in r]
        return float(np.mean(values)) if values else float("nan")

    return [(key, mean(history[:first], key), mean(history[-first:], key)) for key in keys]
