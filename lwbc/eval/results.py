"""``metrics.csv`` of a result folder: its columns, its rows, and reading it back (old files too).

One row per (policy, episode, metric). The episode's columns repeat on each of its rows:
``terminated`` (the episode failed the success rule), ``failure_reason`` ('' when it succeeded,
else one of :data:`lwbc.eval.metrics.FAILURE_REASONS`) and ``failure_time_s`` (when it failed,
seconds since the episode started; ``nan`` when it succeeded). Rows of the paper experiments
(``experiment`` other than ``tracking``) leave the failure columns empty.

Older files are read as they were written: without ``experiment`` / ``category`` (read as
``tracking`` / '') and without the failure columns (a failed episode's reason reads ``unknown``,
its time ``nan``).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import pandas as pd

from lwbc.errors import LwbcError

if TYPE_CHECKING:
    from lwbc.eval.episode import Failure
    from lwbc.eval.runner import Episode

CSV_COLUMNS: tuple[str, ...] = ("policy", "episode", "item", "clip", "difficulty", "seed", "command",
                                "steps", "terminated", "metric", "value", "failure_reason", "failure_time_s",
                                "experiment", "category")
"""``experiment``: ``tracking`` for the [episodes] rows, else the experiment table's name
(:mod:`lwbc.eval.experiments`); ``category``: the experiment's grouping ('' when none)."""
LEGACY_CSV_COLUMNS: tuple[str, ...] = CSV_COLUMNS[:11]
"""Columns of files written before the experiments existed (read as ``tracking``, '')."""
PRE_FAILURE_CSV_COLUMNS: tuple[str, ...] = CSV_COLUMNS[:11] + CSV_COLUMNS[13:]
"""Columns of files written before failure reasons were recorded."""
UNKNOWN_REASON = "unknown"
"""Failure reason of a failed episode read from a file that did not record reasons."""


def episode_rows(policy_name: str, episode: Episode, steps: int, failure: Failure,
                 values: dict[str, float]) -> list[dict[str, object]]:
    """The rows of one finished tracking episode, one per metric."""
    e = episode
    base = {"policy": policy_name, "episode": e.episode_id, "item": e.item, "clip": e.clip,
            "difficulty": e.difficulty, "seed": e.seed, "command": e.command,
            "steps": steps, "terminated": bool(failure), "experiment": "tracking", "category": "",
            "failure_reason": failure.reason, "failure_time_s": failure.time_s}
    return [{**base, "metric": name, "value": float(value)} for name, value in values.items()]


def normalise_rows(rows: pd.DataFrame, source: object) -> pd.DataFrame:
    """Bring a frame read with any known column set to :data:`CSV_COLUMNS` (see the module doc)."""
    columns = tuple(rows.columns)
    if columns not in (LEGACY_CSV_COLUMNS, PRE_FAILURE_CSV_COLUMNS, CSV_COLUMNS):
        raise LwbcError(f"{source}: not a metrics file of this lwbc (columns {list(columns)})")
    if "experiment" not in rows:
        rows["experiment"], rows["category"] = "tracking", ""
    if "failure_reason" not in rows:
        failed = rows["terminated"].astype(str).str.lower().isin(("true", "1"))
        rows["failure_reason"] = failed.map({True: UNKNOWN_REASON, False: ""})
        rows["failure_time_s"] = float("nan")
    # experiment rows are written with na_rep="nan": their reason is empty, not the string "nan"
    rows["failure_reason"] = rows["failure_reason"].astype(str).replace("nan", "")
    rows["failure_time_s"] = pd.to_numeric(rows["failure_time_s"], errors="coerce")
    return rows[list(CSV_COLUMNS)]


def read_metrics_csv(csv_path: Path) -> pd.DataFrame:
    """A ``metrics.csv`` as written, in :data:`CSV_COLUMNS` (older files filled in as the module doc says)."""
    try:
        rows = pd.read_csv(csv_path, on_bad_lines="skip", keep_default_na=False,
                           dtype={"command": str, "item": str, "clip": str, "category": str, "experiment": str,
                                  "failure_reason": str})
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as err:
        raise LwbcError(f"{csv_path}: cannot read the finished episodes ({err})") from err
    return normalise_rows(rows, csv_path)


def read_done(csv_path: Path, metric_names: tuple[str, ...]) -> pd.DataFrame:
    """Rows of episodes whose every metric was written (a row cut off by Ctrl-C is dropped).

    Tracking episodes need every suite metric with a number or an explicit ``nan`` (a metric
    undefined for that episode, e.g. the travel ratio of a clip that does not travel); experiment
    rows are kept on the same condition. A row cut off mid-write has no such value.
    """
    if not csv_path.is_file():
        return pd.DataFrame(columns=list(CSV_COLUMNS))
    rows = read_metrics_csv(csv_path)
    text = rows["value"].astype(str)
    rows["value"] = pd.to_numeric(rows["value"], errors="coerce")
    tracking = rows["experiment"] == "tracking"
    written = rows["value"].notna() | (text.str.lower() == "nan")
    track = rows[tracking & rows["metric"].isin(metric_names) & written]
    complete = track.groupby(["policy", "episode"])["metric"].transform("nunique") == len(metric_names)
    other = rows[~tracking & written]
    return pd.concat([track[complete], other]).drop_duplicates(["policy", "episode", "metric"])


__all__ = ["CSV_COLUMNS", "LEGACY_CSV_COLUMNS", "PRE_FAILURE_CSV_COLUMNS", "UNKNOWN_REASON", "episode_rows",
           "normalise_rows", "read_metrics_csv", "read_done"]
