"""Reports show how tracking episodes failed: the failure-reason table, per clip, and old files without reasons."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd

from lwbc.eval.results import read_result
from lwbc.analysis.tracking_tables import failure_table, failures_by_clip, metric_label, tracking_table
from lwbc.eval.results import CSV_COLUMNS

ENDS = [("turn#s0", "turn", "heading lost", 1.0), ("turn#s1", "turn", "heading lost", 2.0),
        ("walk#s0", "walk", "lost tracking", 1.5), ("walk#s1", "walk", "", float("nan"))]


def _folder(tmp_path: Path, old: bool = False) -> Path:
    rows = []
    for episode, clip, reason, when in ENDS:
        for metric, value in (("success", float(reason == "")), ("motion_quality", 0.8)):
            rows.append(["p", episode, clip, clip, "easy", int(episode[-1]), clip, 50, reason != "", metric, value,
                         reason, when, "tracking", ""])
    frame = pd.DataFrame(rows, columns=list(CSV_COLUMNS))
    if old:
        frame = frame[list(CSV_COLUMNS[:11]) + list(CSV_COLUMNS[13:])]
    tmp_path.mkdir(parents=True, exist_ok=True)
    frame.to_csv(tmp_path / "metrics.csv", index=False, na_rep="nan")
    (tmp_path / "summary.json").write_text(json.dumps({"suite": {"name": "t"}, "policies": [{"name": "p"}]}))
    return tmp_path


def test_failure_table_counts_reasons_with_median_time(tmp_path) -> None:
    """Two heading losses (1 s, 2 s), one lost tracking, one success: counted per reason with median time."""
    table = failure_table(read_result(_folder(tmp_path))).iloc[0]
    assert table["episodes"] == 4 and table["succeeded"] == 1
    assert table["heading lost"] == "2 (median 1.50 s)" and table["lost tracking"] == "1 (median 1.50 s)"


def test_failures_per_clip_name_each_seed(tmp_path) -> None:
    """Per clip, each seed's ending is named: ok or the reason at its time."""
    by_clip = failures_by_clip(read_result(_folder(tmp_path))).set_index("clip")
    assert by_clip.loc["turn", "p"] == "heading lost 1.00 s; heading lost 2.00 s"
    assert by_clip.loc["walk", "p"] == "lost tracking 1.50 s; ok"


def test_old_files_without_reasons_show_unknown(tmp_path) -> None:
    """A metrics file from before failure reasons: failed episodes read as 'unknown'."""
    table = failure_table(read_result(_folder(tmp_path, old=True))).iloc[0]
    assert table["unknown"] == "3" and table["succeeded"] == 1


def test_paper_motion_quality_is_labelled_as_the_papers(tmp_path) -> None:
    """The headline table calls motion quality the paper's, and success the README rule."""
    table = tracking_table(read_result(_folder(tmp_path)))
    assert "paper motion quality" in table.columns and "success (README rule)" in table.columns
    assert metric_label("keypoint_error_mm") == "keypoint_error_mm"
