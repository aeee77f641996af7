"""What ``lwbc eval`` prints without --json: a short headline table and where the results are."""

from __future__ import annotations

import json

from lwbc.cli.eval import run_eval
from lwbc.eval.human import format_aggregate, headline_rows, human_summary

TINY = """format_version = 1
name = "tiny"
[episodes]
length_s = 0.2
seeds = 2
[perturbations]
randomization = false
pushes = false
[metrics]
names = ["success", "motion_quality", "keypoint_error_mm", "joint_error_rad"]
"""


def _agg(mean, low, high, n=4):
    return {"mean": mean, "ci_low": low, "ci_high": high, "n": n}


def test_rates_are_percent_and_missing_values_say_so() -> None:
    """success is shown in percent with its interval; a NaN mean (stored as None) is n/a, an absent one '-'."""
    assert format_aggregate("success", _agg(0.25, 0.0, 0.5)) == "25.0 % [0.0, 50.0]"
    assert format_aggregate("knn_accuracy", _agg(1.0, 1.0, 1.0)) == "100.0 % [100.0, 100.0]"
    assert format_aggregate("motion_quality", _agg(0.7704, 0.7521, 0.789)) == "0.770 [0.752, 0.789]"
    assert format_aggregate("keypoint_error_mm", _agg(190.04, 177.8, 202.9)) == "190.0 [177.8, 202.9]"
    assert format_aggregate("motion_quality", _agg(None, None, None)) == "n/a"
    assert format_aggregate("motion_quality", None) == "-"


def test_headline_metrics_are_chosen_per_experiment_with_a_fallback() -> None:
    """Only the headline metrics of a known experiment are shown, in their order; an experiment
    with none of them shows its first three; a policy without the experiment gets '-'."""
    summary = {"aggregates": {
        "a": {"by_experiment": {
            "tracking": {"joint_error_rad": _agg(0.1, 0.0, 0.2), "keypoint_error_mm": _agg(50, 40, 60),
                         "success": _agg(1.0, 1.0, 1.0)},
            "custom": {"m1": _agg(1, 1, 1), "m2": _agg(2, 2, 2), "m3": _agg(3, 3, 3), "m4": _agg(4, 4, 4)},
            "latent": {"silhouette": _agg(0.5, 0.4, 0.6), "mirror_distance": _agg(1, 1, 1)}}},
        "b": {"by_experiment": {"tracking": {"success": _agg(0.5, 0.0, 1.0)}}}}}
    rows = headline_rows(summary)
    assert [(e, m) for e, m, _ in rows] == [("tracking", "success"), ("tracking", "keypoint_error_mm"),
                                            ("custom", "m1"), ("custom", "m2"), ("custom", "m3"),
                                            ("latent", "silhouette")]
    assert rows[0][2] == {"a": "100.0 % [100.0, 100.0]", "b": "50.0 % [0.0, 100.0]"}
    assert rows[-1][2]["b"] == "-"


def test_eval_without_json_prints_a_short_table_and_the_paths(tmp_path, library_path, capsys) -> None:
    """No JSON on stdout: the suite, one row per headline metric with the policy's mean and CI as in
    summary.json, failure counts, and where metrics.csv / summary.json and the report are."""
    suite = tmp_path / "tiny.toml"
    suite.write_text(TINY)
    out = tmp_path / "out"
    assert run_eval(str(suite), ["test:reference"], out=str(out), motions=str(library_path),
                    finish=lambda d: {"report": str(d / "report.md")}) == 0
    text = capsys.readouterr().out
    summary = json.loads((out / "summary.json").read_text())
    assert len(text) < 2000 and "{" not in text and text.splitlines()[0].startswith("suite tiny, 1 policy")
    rows = {tuple(line.split()[:2]): line for line in text.splitlines()}
    quality = summary["aggregates"]["test:reference"]["by_experiment"]["tracking"]["motion_quality"]
    assert format_aggregate("motion_quality", quality) in rows[("tracking", "motion_quality")]
    assert ("tracking", "success") in rows and ("tracking", "keypoint_error_mm") in rows
    assert ("tracking", "joint_error_rad") not in rows  # not a headline metric
    assert "test:reference: 4 of 4 tracking episodes succeeded" in text
    assert f"results: {out} (metrics.csv, summary.json)" in text and f"report: {out / 'report.md'}" in text


def test_human_summary_of_two_policies_has_a_column_each() -> None:
    summary = {"suite": {"name": "s"}, "bootstrap": {"confidence": 0.9},
               "aggregates": {p: {"by_experiment": {"tracking": {"success": _agg(v, v, v)}}}
                              for p, v in (("cvae", 1.0), ("mlp", 0.0))}}
    text = human_summary(summary, {"out": "eval/s"})
    assert "2 policies" in text and "90 % bootstrap CI" in text
    header, row = text.splitlines()[1:3]
    assert header.split() == ["experiment", "metric", "cvae", "mlp"]
    assert row.split() == ["tracking", "success", "100.0", "%", "[100.0,", "100.0]", "0.0", "%", "[0.0,", "0.0]"]
