"""The result folder of ``lwbc eval``, written and read here only: ``metrics.csv`` (its columns, its
rows, appending them, reading them back, old files too) and reading a finished folder
(``summary.json`` + ``metrics.csv``: :func:`read_result`) for the reports.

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

import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pandas as pd

from lwbc.errors import LwbcError

if TYPE_CHECKING:
    from lwbc.eval.episode import Failure
    from lwbc.eval.planning import Episode

CSV_COLUMNS: tuple[str, ...] = ("policy", "episode", "item", "clip", "difficulty", "seed", "command",
                                "steps", "terminated", "metric", "value", "failure_reason", "failure_time_s",
                                "experiment", "category")
"""``experiment``: ``tracking`` for the [episodes] rows, else the experiment table's name
(:mod:`lwbc.eval.experiments`); ``category``: the experiment's grouping ('' when none)."""
LEGACY_CSV_COLUMNS: tuple[str, ...] = CSV_COLUMNS[:11]
"""Columns of files written before the experiments existed (read as ``tracking``, '')."""
PRE_FAILURE_CSV_COLUMNS: tuple[str, ...] = CSV_COLUMNS[:11] + CSV_COLUMNS[13:]
"""Columns of files written before failure reasons were recorded."""
SUMMARY_FORMAT_VERSION = 1
"""The ``format_version`` of ``summary.json`` (files that do not state one are version 1)."""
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


def file_stem(text: str) -> str:
    """``text`` as a portable file name part (clip, command or policy names may hold any character)."""
    return re.sub(r"[^A-Za-z0-9._-]+", "_", text).strip("._") or "unnamed"


def episode_csv(policy_name: str, episode: Episode, steps: int, failure: Failure, values: dict[str, float]) -> str:
    """The ``metrics.csv`` lines of one finished tracking episode, exactly as they are appended."""
    rows = pd.DataFrame(episode_rows(policy_name, episode, steps, failure, values), columns=list(CSV_COLUMNS))
    return rows.to_csv(header=False, index=False, na_rep="nan")


def append_csv(csv_path: Path, text: str) -> None:
    """Append lines made by :func:`episode_csv` (or an experiment's) to ``metrics.csv``."""
    with csv_path.open("a", encoding="utf-8", newline="") as file:
        file.write(text)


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


@dataclass(frozen=True)
class ResultFolder:
    """A result folder as read from disk."""

    path: Path
    summary: dict[str, Any]
    rows: pd.DataFrame
    """``metrics.csv`` with ``experiment`` and ``category`` always present."""

    @property
    def suite_name(self) -> str:
        """Name of the suite that produced the folder."""
        return str(self.summary.get("suite", {}).get("name", "?"))

    @property
    def policies(self) -> list[dict[str, Any]]:
        """The ``summary.json`` policy records (name, kind, source, sha256, text_encoder)."""
        return list(self.summary.get("policies", []))

    def artifact(self, policy: str, name: str) -> Path | None:
        """``artifacts/<policy slug>/<name>`` when the file exists, else None."""
        path = self.path / "artifacts" / file_stem(policy) / name
        return path if path.is_file() else None

    def artifacts(self, name: str) -> list[tuple[str, Path]]:
        """(policy, path) of every policy that has ``artifacts/<policy>/<name>``."""
        found = [(p["name"], self.artifact(p["name"], name)) for p in self.policies]
        return [(policy, path) for policy, path in found if path is not None]


def read_result_rows(path: Path) -> pd.DataFrame:
    """``metrics.csv`` as a report reads it: strictly one of the known column sets, values numeric, seeds
    integers, ``terminated`` boolean; old files without ``experiment``/``category`` read as tracking."""
    try:
        rows = pd.read_csv(path, keep_default_na=False, dtype={"command": str, "item": str, "clip": str,
                                                               "experiment": str, "category": str,
                                                               "difficulty": str, "episode": str,
                                                               "failure_reason": str})
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError, OSError) as err:
        raise LwbcError(f"{path}: cannot read the metrics file ({err})") from err
    columns = tuple(rows.columns)
    if columns not in (LEGACY_CSV_COLUMNS, PRE_FAILURE_CSV_COLUMNS, CSV_COLUMNS):
        raise LwbcError(f"{path}: not a metrics file of lwbc eval: columns {list(columns)}, expected "
                        f"{list(LEGACY_CSV_COLUMNS)} optionally followed by {list(CSV_COLUMNS[11:13])} and "
                        f"{list(CSV_COLUMNS[13:])}")
    rows = normalise_rows(rows, path)
    rows["experiment"] = rows["experiment"].replace("", "tracking")
    rows["value"] = pd.to_numeric(rows["value"], errors="coerce")
    rows["seed"] = pd.to_numeric(rows["seed"], errors="coerce").fillna(-1).astype(int)
    rows["terminated"] = rows["terminated"].astype(str).str.lower().isin(("true", "1"))
    return rows


def read_result(result_dir: str | Path) -> ResultFolder:
    """Read and check a result folder (``summary.json`` + ``metrics.csv``)."""
    path = Path(result_dir)
    summary_path, csv_path = path / "summary.json", path / "metrics.csv"
    if not path.is_dir() or not (summary_path.exists() or csv_path.exists() or (path / "run.json").exists()):
        raise LwbcError(f"{path}: not a result folder of lwbc eval (no summary.json, metrics.csv or run.json); "
                        "make one with: lwbc eval SUITE --policy CKPT --out DIR")
    if not summary_path.is_file():
        raise LwbcError(f"{summary_path}: missing; the evaluation did not finish (rerun the same lwbc eval "
                        "command with --resume to finish it and write summary.json)")
    if not csv_path.is_file():
        raise LwbcError(f"{csv_path}: missing; a result folder holds metrics.csv next to summary.json")
    try:
        summary = json.loads(summary_path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise LwbcError(f"{summary_path}: not valid JSON ({err})") from err
    if not isinstance(summary, dict) or "suite" not in summary or "policies" not in summary:
        raise LwbcError(f"{summary_path}: not a summary of lwbc eval (needs the keys 'suite' and 'policies')")
    version = summary.get("format_version", SUMMARY_FORMAT_VERSION)  # the earliest summaries did not write it
    if version != SUMMARY_FORMAT_VERSION:
        raise LwbcError(f"{summary_path}: summary format_version {version!r}; this lwbc reads format_version "
                        f"{SUMMARY_FORMAT_VERSION} (rerun the evaluation with this lwbc)")
    return ResultFolder(path, summary, read_result_rows(csv_path))


__all__ = ["CSV_COLUMNS", "SUMMARY_FORMAT_VERSION", "LEGACY_CSV_COLUMNS", "PRE_FAILURE_CSV_COLUMNS", "UNKNOWN_REASON", "episode_rows",
           "file_stem", "episode_csv", "append_csv",
           "normalise_rows", "read_metrics_csv", "read_done", "ResultFolder", "read_result_rows", "read_result"]
