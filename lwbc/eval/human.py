"""What ``lwbc eval`` prints without ``--json``: a short table of the headline metrics and where the results are.

The full numbers stay in ``summary.json`` (and ``--json`` prints the machine-readable result); a
person reading the terminal wants, per policy, the few aggregates the paper reports for each
experiment the suite ran, each with its bootstrap confidence interval, and the path of the report.

Headline metrics per experiment are :data:`HEADLINE_METRICS`, in that order, where the suite
computed them; an experiment that computed none of them (a suite with its own metric list) shows
its first :data:`FALLBACK_METRICS` metrics instead. Rates (``success``, ``*_accuracy``,
``*_pass``) are shown in percent.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

HEADLINE_METRICS: dict[str, tuple[str, ...]] = {
    "tracking": ("success", "motion_quality", "keypoint_error_mm"),
    "stability": ("stability", "success"),
    "generalization": ("success", "motion_quality", "retrieval_accuracy", "command_fidelity"),
    "commands": ("command_fidelity_pass", "command_fidelity", "motion_quality"),
    "interpolation": ("success", "command_fidelity"),
    "latent": ("silhouette", "knn_accuracy"),
    "transitions": ("success", "jerk_ratio", "command_fidelity"),
}
"""The aggregates shown per experiment (the paper's table columns and lwbc's command fidelity)."""
FALLBACK_METRICS = 3
"""Metrics shown for an experiment none of whose headline metrics was computed."""
PERCENT_METRICS: tuple[str, ...] = ("success",)
PERCENT_SUFFIXES: tuple[str, ...] = ("_accuracy", "_pass")


def is_rate(metric: str) -> bool:
    """Whether a metric is a 0-1 rate, shown in percent."""
    return metric in PERCENT_METRICS or metric.endswith(PERCENT_SUFFIXES)


def format_aggregate(metric: str, aggregate: Mapping[str, Any] | None) -> str:
    """``mean [ci_low, ci_high]`` (percent for rates; ``n/a`` when the mean is missing or not finite)."""
    if not aggregate:
        return "-"
    mean = aggregate.get("mean")
    if mean is None or not math.isfinite(float(mean)):
        return "n/a"
    scale, unit = (100.0, " %") if is_rate(metric) else (1.0, "")

    def number(value: Any) -> str:
        value = float(value) * scale
        return f"{value:.1f}" if scale != 1.0 or abs(value) >= 10 else f"{value:.3f}"

    low, high = aggregate.get("ci_low"), aggregate.get("ci_high")
    interval = f" [{number(low)}, {number(high)}]" if low is not None and high is not None else ""
    return f"{number(mean)}{unit}{interval}"


def headline_rows(summary: Mapping[str, Any]) -> list[tuple[str, str, dict[str, str]]]:
    """``(experiment, metric, {policy: cell})`` for every headline metric of every experiment run."""
    aggregates: Mapping[str, Any] = summary.get("aggregates", {})
    experiments: list[str] = []
    for per_policy in aggregates.values():
        experiments += [e for e in per_policy.get("by_experiment", {}) if e not in experiments]
    rows = []
    for experiment in experiments:
        computed: list[str] = []
        for per_policy in aggregates.values():
            metrics = per_policy.get("by_experiment", {}).get(experiment, {})
            computed += [m for m in metrics if m != "by_category" and m not in computed]
        wanted = [m for m in HEADLINE_METRICS.get(experiment, ()) if m in computed] or computed[:FALLBACK_METRICS]
        for metric in wanted:
            cells = {policy: format_aggregate(metric, per_policy.get("by_experiment", {}).get(experiment, {})
                                              .get(metric)) for policy, per_policy in aggregates.items()}
            rows.append((experiment, metric, cells))
    return rows


def failure_line(policy: str, reasons: Mapping[str, Any]) -> str | None:
    """``policy: 3 of 58 tracking episodes succeeded; heading lost 32, lost tracking 25`` (None without episodes)."""
    episodes = reasons.get("episodes")
    if not episodes:
        return None
    counts = [f"{reason} {entry['count']}" for reason, entry in reasons.items()
              if isinstance(entry, Mapping) and "count" in entry]
    tail = f"; {', '.join(counts)}" if counts else ""
    return f"  {policy}: {reasons.get('succeeded', 0)} of {episodes} tracking episodes succeeded{tail}"


def format_table(header: list[str], rows: list[list[str]]) -> str:
    """Left-aligned columns separated by two spaces."""
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]
    return "\n".join("  ".join(cell.ljust(w) for cell, w in zip(r, widths)).rstrip() for r in [header, *rows])


def human_summary(summary: Mapping[str, Any], result: Mapping[str, Any]) -> str:
    """The text ``lwbc eval`` prints without ``--json`` (see the module docstring)."""
    policies = list(summary.get("aggregates", {}))
    suite = summary.get("suite", {}).get("name", result.get("suite", "?"))
    confidence = 100.0 * float(summary.get("bootstrap", {}).get("confidence", 0.95))
    lines = [(f"suite {suite}, {len(policies)} polic{'y' if len(policies) == 1 else 'ies'}: "
              f"headline metrics, mean [{confidence:g} % bootstrap CI over episodes]")]
    rows = headline_rows(summary)
    if rows:
        lines.append(format_table(["experiment", "metric", *policies],
                                  [[e, m, *(cells[p] for p in policies)] for e, m, cells in rows]))
    failures = [failure_line(p, a.get("failure_reasons", {}))
                for p, a in summary.get("aggregates", {}).items()]
    if any(failures):
        lines.append("tracking episodes:")
        lines += [f for f in failures if f]
    ray = result.get("ray")
    if ray:
        lines.append(f"ray: {ray.get('workers')} workers on {ray.get('nodes')} node(s) at {ray.get('address')}, "
                     f"{ray.get('retries', 0)} retries")
    lines.append(f"results: {result.get('out')} (metrics.csv, summary.json)")
    if result.get("report"):
        lines.append(f"report: {result['report']}")
    return "\n".join(lines)


__all__ = ["HEADLINE_METRICS", "FALLBACK_METRICS", "is_rate", "format_aggregate", "headline_rows", "failure_line",
           "format_table", "human_summary"]
