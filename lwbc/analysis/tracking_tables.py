"""The tracking part of a report: headline table per difficulty, every metric, failure reasons.

Success is the one rule of :mod:`lwbc.eval.metrics` (README "Success rule"); the paper's motion
quality is shown under that name ("paper motion quality") because it is the paper's definition,
not the success rule. Every aggregate is the episode-level bootstrap mean [95 % CI].
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from lwbc.eval.stats import bootstrap_mean_ci

if TYPE_CHECKING:
    from lwbc.eval.results import ResultFolder

HEADLINE_METRICS: tuple[str, ...] = ("success", "motion_quality", "keypoint_error_mm", "root_pos_error_m",
                                     "root_yaw_error_deg", "contact_agreement", "push_count")
"""Metrics of the per-difficulty table (those present in the folder); the full list follows it."""
PERCENT_METRICS: tuple[str, ...] = ("success", "stability", "motion_quality", "single_support_share",
                                    "ref_single_support_share", "contact_agreement")
METRIC_LABELS: dict[str, str] = {"motion_quality": "paper motion quality",
                                 "success": "success (README rule)"}
"""Column titles that differ from the metric name."""


def metric_label(metric: str) -> str:
    """How a report titles ``metric``."""
    return METRIC_LABELS.get(metric, metric)


def _cell(values: pd.Series | np.ndarray, percent: bool) -> str:
    from lwbc.analysis.tables import format_ci

    agg = bootstrap_mean_ci(np.asarray(values, np.float64))
    return format_ci(agg.mean, agg.ci_low, agg.ci_high, percent)


def _tracking(result: ResultFolder) -> pd.DataFrame:
    return result.rows[result.rows["experiment"] == "tracking"]


def tracking_table(result: ResultFolder) -> pd.DataFrame | None:
    """Headline tracking metrics per policy and difficulty (plus all clips), mean [95 % CI]."""
    rows = _tracking(result)
    if rows.empty:
        return None
    present = list(dict.fromkeys(rows["metric"]))
    metrics = [m for m in HEADLINE_METRICS if m in present] or present
    table = []
    for p in result.policies:
        mine = rows[rows["policy"] == p["name"]]
        groups = [(d, g) for d, g in mine.groupby("difficulty", sort=True)] + [("all", mine)]
        for difficulty, group in groups:
            cells = {metric_label(m): _cell(group.loc[group["metric"] == m, "value"], m in PERCENT_METRICS)
                     for m in metrics}
            table.append({"policy": p["name"], "difficulty": difficulty, "episodes": group["episode"].nunique(),
                          **cells})
    return pd.DataFrame(table)


def all_metrics_table(result: ResultFolder) -> pd.DataFrame | None:
    """Every tracking metric (rows) per policy (columns), over all clips, mean [95 % CI]."""
    rows = _tracking(result)
    if rows.empty:
        return None
    table = []
    for metric in dict.fromkeys(rows["metric"]):
        entry = {"metric": metric_label(metric)}
        for p in result.policies:
            values = rows.loc[(rows["policy"] == p["name"]) & (rows["metric"] == metric), "value"]
            entry[p["name"]] = _cell(values, metric in PERCENT_METRICS)
        table.append(entry)
    return pd.DataFrame(table)


def failure_table(result: ResultFolder) -> pd.DataFrame | None:
    """Per policy: episodes, successes, and per failure reason the count and median time of the failure."""
    rows = _tracking(result)
    if rows.empty:
        return None
    episodes = rows.drop_duplicates(["policy", "episode"])
    reasons = sorted(r for r in episodes["failure_reason"].unique() if r)
    table = []
    for p in result.policies:
        mine = episodes[episodes["policy"] == p["name"]]
        entry: dict[str, object] = {"policy": p["name"], "episodes": len(mine),
                                    "succeeded": int((mine["failure_reason"] == "").sum())}
        for reason in reasons:
            hit = mine[mine["failure_reason"] == reason]
            when = hit["failure_time_s"].dropna()
            entry[reason] = f"{len(hit)}" + (f" (median {when.median():.2f} s)" if len(when) else "")
        table.append(entry)
    return pd.DataFrame(table)


def failures_by_clip(result: ResultFolder) -> pd.DataFrame | None:
    """Clip x policy: how its episodes ended (``ok`` or the failure reason at its time), seeds joined."""
    rows = _tracking(result)
    if rows.empty:
        return None
    episodes = rows.drop_duplicates(["policy", "episode"])
    table = []
    for item, group in episodes.groupby("item", sort=False):
        entry = {"clip": item}
        for p in result.policies:
            mine = group[group["policy"] == p["name"]].sort_values("seed")
            entry[p["name"]] = "; ".join("ok" if not r.failure_reason else
                                         f"{r.failure_reason} {r.failure_time_s:.2f} s" if np.isfinite(r.failure_time_s)
                                         else r.failure_reason for r in mine.itertuples())
        table.append(entry)
    return pd.DataFrame(table)


def tracking_section(result: ResultFolder) -> list[str]:
    """Headline table per difficulty, the failure-reason table, every metric, and a bar figure."""
    from lwbc.analysis.plots import plot_metric_bars
    from lwbc.analysis.tables import ci_frame, markdown_table

    table = tracking_table(result)
    if table is None:
        return ["## Tracking", "", "_Not in this result folder (no `tracking` episodes)._", ""]
    lines = ["## Tracking (per difficulty)", "",
             "Success: the README's success rule (end of the clip without a fall, mean keypoint error never "
             "above 0.5 m, heading error never above 45 deg). Paper motion quality: the paper's definition.", "",
             markdown_table(table), ""]
    failures = failure_table(result)
    if failures is not None:
        lines += ["## Failure reasons", "", markdown_table(failures), ""]
        by_clip = failures_by_clip(result)
        if by_clip is not None and len(result.policies):
            lines += ["<details><summary>per clip</summary>", "", markdown_table(by_clip), "", "</details>", ""]
    full = all_metrics_table(result)
    if full is not None:
        lines += ["## Tracking metrics (all clips)", "", markdown_table(full), ""]
    rows = _tracking(result)
    metric = "motion_quality" if (rows["metric"] == "motion_quality").any() else str(rows["metric"].iloc[0])
    png = plot_metric_bars(ci_frame(rows, metric, "difficulty"), "difficulty", result.path / "tracking.png",
                           f"Tracking: {metric_label(metric)} per difficulty", metric_label(metric))
    return lines + [f"![tracking]({png.name})", ""]


__all__ = ["HEADLINE_METRICS", "PERCENT_METRICS", "METRIC_LABELS", "metric_label", "tracking_table",
           "all_metrics_table", "failure_table", "failures_by_clip", "tracking_section"]
