"""Comparing two result folders: paired differences with CIs, written files, mismatched suites refused."""

from __future__ import annotations

import json

import pandas as pd
import pytest
from test_report import write_result

from lwbc.analysis.compare import compare_results
from lwbc.cli.compare import run_compare
from lwbc.errors import LwbcError


def _row(table: pd.DataFrame, policy: str, experiment: str, metric: str) -> pd.Series:
    return table[(table["policy_a"] == policy) & (table["experiment"] == experiment)
                 & (table["metric"] == metric)].iloc[0]


def test_constant_shift_is_found_exactly(tmp_path) -> None:
    """B = A + 0.05 on every quality value: the paired difference is 0.05 with a zero-width CI."""
    a, b = write_result(tmp_path / "a"), write_result(tmp_path / "b", shift=0.05)
    row = _row(compare_results(a, b).table, "cvae_a", "tracking", "motion_quality")
    assert row["diff_mean"] == pytest.approx(0.05) and row["diff_ci_high"] - row["diff_ci_low"] < 1e-9
    assert row["n_paired"] == 6 and row["significant"]


def test_identical_folders_differ_by_zero(tmp_path) -> None:
    """The same results compared with themselves give zero differences that are not significant."""
    a = write_result(tmp_path / "a")
    table = compare_results(a, a).table
    assert (table["diff_mean"].abs() < 1e-12).all() and not table["significant"].any()


def test_unmatched_episodes_are_counted_not_paired(tmp_path) -> None:
    """Episodes on one side only are left out of the pairing and reported as unpaired."""
    a, b = write_result(tmp_path / "a"), write_result(tmp_path / "b")
    rows = pd.read_csv(b / "metrics.csv", keep_default_na=False)
    rows[rows["episode"] != "walk#s0"].to_csv(b / "metrics.csv", index=False)
    row = _row(compare_results(a, b).table, "cvae_a", "tracking", "motion_quality")
    assert row["n_paired"] == 5 and row["n_unpaired"] == 1


def test_files_written_to_out_and_json_line(tmp_path, capsys) -> None:
    """--out receives comparison.md/json; --json prints one object as the last line."""
    a, b = write_result(tmp_path / "a"), write_result(tmp_path / "b", shift=0.01)
    assert run_compare(str(a), str(b), out=str(tmp_path / "cmp"), as_json=True) == 0
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert (tmp_path / "cmp" / "comparison.md").read_text().startswith("# Comparison on suite `paper`")
    saved = json.loads((tmp_path / "cmp" / "comparison.json").read_text())
    assert saved["differences"] == result["differences"] and len(saved["differences"]) > 4


def test_default_output_is_folder_b(tmp_path, capsys) -> None:
    """Without --out the comparison lands in the second folder."""
    a, b = write_result(tmp_path / "a"), write_result(tmp_path / "b")
    run_compare(str(a), str(b))
    assert (b / "comparison.md").is_file() and "B - A [95 % CI]" in capsys.readouterr().out


def test_mismatched_suites_are_refused(tmp_path) -> None:
    """Results of different suites cannot be paired: one message naming both suites."""
    a, b = write_result(tmp_path / "a"), write_result(tmp_path / "b", suite="tracking")
    with pytest.raises(LwbcError, match="different suites.*'paper'.*'tracking'"):
        compare_results(a, b)


def test_unpairable_policies_are_refused(tmp_path) -> None:
    """Several policies per side with no shared names cannot be matched."""
    a = write_result(tmp_path / "a")
    b = write_result(tmp_path / "b", policies=("x", "y"), artifacts=False)
    with pytest.raises(LwbcError, match="cannot pair the policies"):
        compare_results(a, b)


def test_single_policies_pair_across_names(tmp_path) -> None:
    """One policy per side is compared even when the names differ (a retrained checkpoint)."""
    a = write_result(tmp_path / "a", policies=("old",), artifacts=False)
    b = write_result(tmp_path / "b", policies=("new",), artifacts=False, shift=0.02)
    row = compare_results(a, b).table.iloc[0]
    assert (row["policy_a"], row["policy_b"]) == ("old", "new")


def test_results_on_different_motion_libraries_are_refused(tmp_path) -> None:
    """Episodes of different libraries do not pair up (this used to exit 0 with a NaN table)."""
    a, b = write_result(tmp_path / "a"), write_result(tmp_path / "b")
    summary = json.loads((b / "summary.json").read_text())
    summary["motions"] = "other-library.npz"
    (b / "summary.json").write_text(json.dumps(summary))
    with pytest.raises(LwbcError, match="different motion libraries"):
        compare_results(a, b)
