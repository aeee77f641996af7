"""Paired comparison of two result folders of the same suite: B minus A per metric, with bootstrap CIs.

Episodes are matched by experiment, ``episode`` key and seed, so each difference is taken on
the same clip or command under the same randomisation draw; an episode present on one side only
is counted but not used. Policies are matched by name; two folders holding one policy each are
compared whatever the names (a checkpoint against its retrained successor).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from lwbc.errors import LwbcError
from lwbc.eval.stats import bootstrap_mean_ci, paired_difference

KEY = ["experiment", "episode", "seed"]


@dataclass(frozen=True)
class Comparison:
    """Result of :func:`compare_results`."""

    dir_a: Path
    dir_b: Path
    suite: str
    table: pd.DataFrame
    """One row per (policy pair, experiment, metric): means, paired difference b - a with CI, counts."""


def _policy_pairs(names_a: list[str], names_b: list[str], dir_a: Path, dir_b: Path) -> list[tuple[str, str]]:
    common = [n for n in names_a if n in names_b]
    if common:
        return [(n, n) for n in common]
    if len(names_a) == 1 and len(names_b) == 1:
        return [(names_a[0], names_b[0])]
    raise LwbcError(f"cannot pair the policies of {dir_a} ({', '.join(names_a)}) with those of {dir_b} "
                    f"({', '.join(names_b)}): no shared name, and more than one policy on a side")


def compare_results(dir_a: str | Path, dir_b: str | Path) -> Comparison:
    """Paired differences (B - A) of every metric both folders computed, per experiment."""
    from lwbc.eval.results import read_result

    a, b = read_result(dir_a), read_result(dir_b)
    suite_a, suite_b = a.summary.get("suite", {}), b.summary.get("suite", {})
    if suite_a.get("name") != suite_b.get("name") or suite_a.get("sha256") != suite_b.get("sha256"):
        raise LwbcError(f"{a.path} and {b.path} come from different suites ({suite_a.get('name')!r} sha256 "
                        f"{str(suite_a.get('sha256'))[:12]} vs {suite_b.get('name')!r} sha256 "
                        f"{str(suite_b.get('sha256'))[:12]}); only runs of the same suite file pair up episode "
                        "by episode")
    motions_a, motions_b = a.summary.get("motions"), b.summary.get("motions")
    if motions_a != motions_b:
        raise LwbcError(f"{a.path} and {b.path} were run on different motion libraries ({motions_a!r} vs "
                        f"{motions_b!r}); their episodes do not pair up")
    names = [[p["name"] for p in r.policies] for r in (a, b)]
    rows = []
    for name_a, name_b in _policy_pairs(names[0], names[1], a.path, b.path):
        side_a, side_b = a.rows[a.rows["policy"] == name_a], b.rows[b.rows["policy"] == name_b]
        for (experiment, metric), ga in side_a.groupby(["experiment", "metric"], sort=False):
            gb = side_b[(side_b["experiment"] == experiment) & (side_b["metric"] == metric)]
            if gb.empty:
                continue
            merged = ga[KEY + ["value"]].merge(gb[KEY + ["value"]], on=KEY, suffixes=("_a", "_b"))
            if merged.empty:  # nothing pairs up: a row of NaN would read as a result
                continue
            diff = paired_difference(merged["value_b"].to_numpy(), merged["value_a"].to_numpy())
            rows.append({"policy_a": name_a, "policy_b": name_b, "experiment": experiment, "metric": metric,
                         "mean_a": bootstrap_mean_ci(merged["value_a"].to_numpy()).mean,
                         "mean_b": bootstrap_mean_ci(merged["value_b"].to_numpy()).mean,
                         "diff_mean": diff.mean, "diff_ci_low": diff.ci_low, "diff_ci_high": diff.ci_high,
                         "n_paired": diff.n, "n_unpaired": len(ga) + len(gb) - 2 * len(merged),
                         "significant": bool(diff.n and (diff.ci_low > 0 or diff.ci_high < 0))})
    if not rows:
        raise LwbcError(f"{a.path} and {b.path} share no (policy, experiment, metric) to compare")
    return Comparison(a.path, b.path, str(suite_a.get("name")), pd.DataFrame(rows))


def comparison_markdown(comparison: Comparison) -> str:
    """The comparison as a markdown document (one table)."""
    from lwbc.analysis.tables import format_ci, markdown_table

    t = comparison.table
    view = pd.DataFrame({
        "policy (A -> B)": [f"{x} -> {y}" if x != y else x for x, y in zip(t["policy_a"], t["policy_b"])],
        "experiment": t["experiment"], "metric": t["metric"],
        "A": [f"{v:.4g}" for v in t["mean_a"]], "B": [f"{v:.4g}" for v in t["mean_b"]],
        "B - A [95 % CI]": [format_ci(m, lo, hi, digits=3) for m, lo, hi in
                            zip(t["diff_mean"], t["diff_ci_low"], t["diff_ci_high"])],
        "paired": t["n_paired"], "CI excludes 0": np.where(t["significant"], "yes", "no")})
    return (f"# Comparison on suite `{comparison.suite}`\n\n- A: `{comparison.dir_a}`\n- B: `{comparison.dir_b}`\n\n"
            "Paired by experiment, episode and seed; percentile bootstrap over paired episodes.\n\n"
            + markdown_table(view) + "\n")


def comparison_json(comparison: Comparison) -> dict[str, Any]:
    """JSON-ready form (NaN as null)."""
    records = comparison.table.astype(object).where(comparison.table.notna(), None).to_dict(orient="records")
    return {"suite": comparison.suite, "dir_a": str(comparison.dir_a), "dir_b": str(comparison.dir_b),
            "differences": records}


def write_comparison(comparison: Comparison, out_dir: str | Path | None = None) -> tuple[Path, Path]:
    """Write ``comparison.md`` and ``comparison.json`` into ``out_dir`` (default: folder B)."""
    out = Path(out_dir) if out_dir is not None else comparison.dir_b
    out.mkdir(parents=True, exist_ok=True)
    md, js = out / "comparison.md", out / "comparison.json"
    md.write_text(comparison_markdown(comparison), encoding="utf-8")
    js.write_text(json.dumps(comparison_json(comparison), indent=2), encoding="utf-8")
    return md, js


__all__ = ["Comparison", "compare_results", "comparison_markdown", "comparison_json", "write_comparison"]
