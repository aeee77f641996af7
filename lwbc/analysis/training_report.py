"""Training reports from saved runs: the learning curve and the configuration, from files only."""

from __future__ import annotations

import json
from pathlib import Path

import torch

from lwbc.errors import LwbcError

CURVE_KEYS = (
    ("Reward/keypoint_tracking", "keypoint tracking (per step)"),
    ("Reward/joint_tracking", "joint tracking (per step)"),
    ("Episode/length_s", "finished-episode length (s)"),
    ("Reward/termination", "terminations per world-step"),
)


def read_training_history(run_dir: str | Path) -> tuple[list[dict], dict]:
    """Per-iteration history and configuration of a teacher run, from its latest checkpoint."""
    run_dir = Path(run_dir)
    marker = run_dir / "checkpoints" / "latest.txt"
    if not marker.is_file():
        raise LwbcError(f"{run_dir}: no teacher run here (missing checkpoints/latest.txt)")
    state = torch.load(run_dir / "checkpoints" / marker.read_text().strip(), weights_only=True)
    return json.loads(state["history_json"]), json.loads(state["config_json"])


def plot_learning_curve(history: list[dict], png: str | Path, smooth: int = 20) -> Path:
    """Four panels (tracking rewards, episode length, termination rate) against iterations."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    if not history:
        raise LwbcError("the run has no iterations yet")
    it = np.array([h["iteration"] for h in history])
    fig, axes = plt.subplots(2, 2, figsize=(10, 6), sharex=True)
    for ax, (key, label) in zip(axes.flat, CURVE_KEYS):
        y = np.array([h.get(key, np.nan) for h in history], dtype=float)
        ax.plot(it, y, color="0.8", lw=0.8)
        if len(y) >= smooth:
            kernel = np.ones(smooth) / smooth
            valid = np.convolve(np.nan_to_num(y), kernel, mode="valid")
            ax.plot(it[smooth - 1:], valid, color="C0", lw=1.5)
        ax.set_title(label, fontsize=10)
        ax.grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("PPO iteration")
    fig.tight_layout()
    png = Path(png)
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=110)
    plt.close(fig)
    return png


def tracking_table(summary: dict, policy: str) -> str:
    """Markdown table of a tracking evaluation (overall and per difficulty) from ``summary.json``."""
    aggregates = summary["aggregates"][policy]
    rows = [("overall", aggregates["overall"])]
    rows += [(name, values) for name, values in sorted(aggregates.get("by_difficulty", {}).items())]
    metrics = [("success", "success", "{:.1%}"), ("motion_quality", "motion quality", "{:.3f}"),
               ("keypoint_error_mm", "keypoint error (mm)", "{:.0f}"),
               ("root_keypoint_error_mm", "root-relative keypoint error (mm)", "{:.0f}"),
               ("joint_error_rad", "joint error (rad)", "{:.3f}")]
    lines = ["| clips | " + " | ".join(label for _, label, _ in metrics) + " |",
             "|---" * (len(metrics) + 1) + "|"]
    for name, values in rows:
        cells = []
        for key, _, fmt in metrics:
            entry = values.get(key)
            if isinstance(entry, dict):
                cells.append(f"{fmt.format(entry['mean'])} [{fmt.format(entry['ci_low'])}, {fmt.format(entry['ci_high'])}]")
            else:
                cells.append("n/a")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
