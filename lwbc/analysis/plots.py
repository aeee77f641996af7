"""Report figures with matplotlib's Agg backend: no display is needed and the same data draws the same PNG.

Each function takes plain arrays (already read from a result folder), writes one PNG and
returns its path; none of them computes a metric, so a figure shows exactly the numbers of the
report's tables.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

DPI = 110


def _save(fig: plt.Figure, out_png: str | Path) -> Path:
    out = Path(out_png)
    out.parent.mkdir(parents=True, exist_ok=True)
    # a fixed creation date keeps the bytes of two renders of the same data identical
    fig.savefig(out, dpi=DPI, metadata={"Software": None})
    plt.close(fig)
    return out


def plot_metric_bars(frame: pd.DataFrame, group_col: str, out_png: str | Path, title: str, ylabel: str,
                     scale: float = 1.0) -> Path:
    """Grouped bars of ``mean`` per ``policy`` and ``group_col``, with ``ci_low``/``ci_high`` error bars."""
    groups = list(dict.fromkeys(frame[group_col]))
    policies = list(dict.fromkeys(frame["policy"]))
    width = 0.8 / max(1, len(policies))
    fig, ax = plt.subplots(figsize=(max(5.0, 1.4 * len(groups) * max(1, len(policies)) ** 0.5), 3.6))
    x = np.arange(len(groups))
    for k, policy in enumerate(policies):
        mine = frame[frame["policy"] == policy].set_index(group_col).reindex(groups)
        mean = scale * mine["mean"].to_numpy(np.float64)
        low = scale * mine["ci_low"].to_numpy(np.float64)
        high = scale * mine["ci_high"].to_numpy(np.float64)
        err = np.nan_to_num(np.vstack([mean - low, high - mean]), nan=0.0)
        ax.bar(x + (k - (len(policies) - 1) / 2) * width, mean, width, yerr=err, capsize=3, label=str(policy))
    ax.set_xticks(x, [str(g) for g in groups])
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return _save(fig, out_png)


def plot_tsne(embedding: np.ndarray, point_command: np.ndarray, commands: list[str], categories: list[str],
              mirror_of: list[int], out_png: str | Path, title: str = "t-SNE of CVAE latent means") -> Path:
    """Scatter of a 2-D embedding coloured by command category, mirror pairs joined at their centroids."""
    emb = np.asarray(embedding, np.float64)
    idx = np.asarray(point_command, np.int64)
    fig, ax = plt.subplots(figsize=(6.4, 5.2))
    names = list(dict.fromkeys(categories))
    colours = {c: plt.get_cmap("tab10")(i % 10) for i, c in enumerate(names)}
    markers = "os^Dvp*hX<>"
    centroids = np.full((len(commands), 2), np.nan)
    for k, text in enumerate(commands):
        mine = emb[idx == k]
        if not len(mine):
            continue
        centroids[k] = mine.mean(axis=0)
        ax.scatter(mine[:, 0], mine[:, 1], s=6, alpha=0.5, color=colours[categories[k]],
                   marker=markers[k % len(markers)], label=f"{categories[k]}: {text}")
    drawn = set()
    for k, m in enumerate(mirror_of):
        pair = tuple(sorted((k, int(m))))
        if m < 0 or pair in drawn or not np.isfinite(centroids[list(pair)]).all():
            continue
        drawn.add(pair)
        ax.plot(centroids[list(pair), 0], centroids[list(pair), 1], "k--", lw=1.0, alpha=0.7)
        ax.scatter(centroids[list(pair), 0], centroids[list(pair), 1], s=60, facecolors="none", edgecolors="k")
    ax.set_title(title + (" (dashed: mirror pairs)" if drawn else ""), fontsize=10)
    ax.set_xlabel("t-SNE 1")
    ax.set_ylabel("t-SNE 2")
    ax.legend(fontsize=6, markerscale=2, loc="best")
    fig.tight_layout()
    return _save(fig, out_png)


def plot_interpolation(com_xy: np.ndarray, alpha: np.ndarray, methods: list[str], out_png: str | Path,
                       command_a: str = "", command_b: str = "") -> Path:
    """Centre-of-mass ground paths, one panel per blending method, one line per alpha (colour = alpha)."""
    paths = np.asarray(com_xy, np.float64)
    alphas = np.asarray(alpha, np.float64)
    cmap = plt.get_cmap("viridis")
    span = max(float(alphas.max() - alphas.min()), 1e-9) if len(alphas) else 1.0
    fig, axes = plt.subplots(1, len(methods), figsize=(4.6 * len(methods), 4.2), squeeze=False)
    for ax, m, method in zip(axes[0], range(len(methods)), methods):
        if not np.isfinite(paths[m]).any():
            ax.text(0.5, 0.5, f"{method} blending\nnot available", ha="center", va="center", transform=ax.transAxes)
        for a, value in enumerate(alphas):
            xy = paths[m, a]
            ax.plot(xy[:, 0], xy[:, 1], color=cmap((value - alphas.min()) / span), lw=1.4)
        ax.plot(0.0, 0.0, "ko", ms=4)
        ax.set_title(f"{method} blending", fontsize=10)
        ax.set_xlabel("x (m, forward)")
        ax.set_ylabel("y (m, left)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
    mappable = plt.cm.ScalarMappable(cmap=cmap, norm=plt.Normalize(alphas.min(initial=0), alphas.max(initial=1)))
    fig.colorbar(mappable, ax=list(axes[0]), label="alpha (0: command A, 1: command B)")
    if command_a or command_b:
        fig.suptitle(f"A: {command_a!r}   B: {command_b!r}", fontsize=8)
    return _save(fig, out_png)


def plot_transitions(time_s: np.ndarray, command_index: np.ndarray, jerk: np.ndarray, action_rate: np.ndarray,
                     fallen: np.ndarray, sequences: list[str], out_png: str | Path) -> Path:
    """Per sequence: pelvis jerk and action rate over time, dotted lines at command switches, x at a fall."""
    t = np.asarray(time_s, np.float64)
    n = len(sequences)
    fig, axes = plt.subplots(n, 1, figsize=(8.0, 2.2 * n + 0.4), squeeze=False, sharex=True)
    for s, ax in enumerate(axes[:, 0]):
        ax.plot(t, jerk[s], color="C0", lw=1.0, label="pelvis jerk (m/s^3)")
        ax.set_ylabel("jerk", color="C0")
        twin = ax.twinx()
        twin.plot(t, action_rate[s], color="C1", lw=1.0, label="action rate (rad/s)")
        twin.set_ylabel("action rate", color="C1")
        for k in np.flatnonzero(np.diff(np.asarray(command_index[s])) != 0):
            ax.axvline(t[k + 1], color="k", ls=":", lw=1.0)
        falls = np.flatnonzero(np.asarray(fallen[s], bool))
        if len(falls):
            ax.plot(t[falls[0]], 0.0, "rx", ms=10, mew=2, label="fall")
        ax.set_title(sequences[s], fontsize=8)
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("time (s)")
    fig.tight_layout()
    return _save(fig, out_png)


__all__ = ["plot_metric_bars", "plot_tsne", "plot_interpolation", "plot_transitions"]
