"""Table text of the reports: bootstrap aggregates as ``mean [low, high]`` and GitHub markdown tables."""

from __future__ import annotations

import numpy as np
import pandas as pd

from lwbc.eval.stats import bootstrap_mean_ci


def format_ci(mean: float, low: float, high: float, percent: bool = False, digits: int = 3) -> str:
    """``mean [low, high]`` (percent: values x 100 with one decimal and a % sign); "n/a" for NaN or None.

    None is how ``summary.json`` stores an aggregate without values (e.g. a paired difference of a
    metric no episode defined)."""
    if mean is None or not np.isfinite(mean):
        return "n/a"
    if low is None or high is None:
        low = high = float("nan")
    if percent:
        return f"{100 * mean:.1f} % [{100 * low:.1f}, {100 * high:.1f}]"
    return f"{mean:.{digits}g} [{low:.{digits}g}, {high:.{digits}g}]"


def aggregate(values: pd.Series | np.ndarray, percent: bool = False) -> str:
    """Bootstrap mean [95 % CI] of some episodes' values as table text."""
    agg = bootstrap_mean_ci(np.asarray(values, np.float64))
    return format_ci(agg.mean, agg.ci_low, agg.ci_high, percent)


def markdown_table(frame: pd.DataFrame) -> str:
    """A GitHub markdown table of ``frame`` (index dropped; cells as text, '|' escaped)."""
    def cell(value: object) -> str:
        return str(value).replace("|", "\\|").replace("\n", " ")

    head = "| " + " | ".join(cell(c) for c in frame.columns) + " |"
    rule = "|" + "|".join("---" for _ in frame.columns) + "|"
    body = ["| " + " | ".join(cell(v) for v in row) + " |" for row in frame.itertuples(index=False)]
    return "\n".join([head, rule, *body])


def ci_frame(rows: pd.DataFrame, metric: str, group_col: str) -> pd.DataFrame:
    """policy x group bootstrap aggregates of one metric, for the bar figures."""
    out = []
    for (policy, group), g in rows[rows["metric"] == metric].groupby(["policy", group_col], sort=False):
        agg = bootstrap_mean_ci(g["value"].to_numpy())
        out.append({"policy": policy, group_col: group, "mean": agg.mean, "ci_low": agg.ci_low,
                    "ci_high": agg.ci_high})
    return pd.DataFrame(out, columns=["policy", group_col, "mean", "ci_low", "ci_high"])


__all__ = ["format_ci", "aggregate", "markdown_table", "ci_frame"]
