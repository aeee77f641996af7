"""Limits on counts and durations: each refusal is one line, before any work (regression examples)."""

from __future__ import annotations

import time

import pytest

from lwbc import cli
from lwbc.errors import LwbcError
from lwbc.eval.plan import parse_plan
from lwbc.limits import MAX_PLAN_S, check_limit


def test_check_limit_refuses_non_finite_and_too_large_values() -> None:
    """inf, nan and values above the limit are errors; values within pass through."""
    assert check_limit("x", 5, 10) == 5
    for bad in (float("inf"), float("nan"), 11):
        with pytest.raises(LwbcError):
            check_limit("x", bad, 10)


def test_a_plan_line_of_1e9_seconds_is_refused() -> None:
    """walk: 1e9 used to allocate terabytes; now it names the limit."""
    with pytest.raises(LwbcError, match=f"limit of {MAX_PLAN_S:g}"):
        parse_plan("walk: 1e9\n", "<test>")


@pytest.mark.parametrize(("key", "value"), [("seeds", "100000000"), ("length_s", "1e9")])
def test_suites_with_huge_counts_are_refused_within_two_seconds(key, value, tmp_path, capsys) -> None:
    """seeds = 1e8 used to hang and grow to gigabytes; length_s = 1e9 raised MemoryError."""
    from lwbc.eval.suite import resolve_suite_path

    text = resolve_suite_path("smoke").read_text()
    lines = [f"{key} = {value}" if line.split("=")[0].strip() == key and not line.startswith("[") else line
             for line in text.splitlines()]
    suite = tmp_path / "huge.toml"
    suite.write_text("\n".join(lines) + "\n")
    start = time.perf_counter()
    code = cli.main(["eval", str(suite), "--policy", "test:stand", "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2 and "limit" in err and err.count("\n") == 1, err
    assert time.perf_counter() - start < 2.0


def test_a_bad_clip_name_in_an_experiment_is_reported_before_any_episode(tmp_path, capsys) -> None:
    """A [stability] clip that is not in the library fails at once (it used to fail after the tracking episodes)."""
    from lwbc.eval.suite import resolve_suite_path

    text = resolve_suite_path("smoke").read_text()
    assert "[stability]" in text
    lines = text.splitlines()
    start = lines.index("[stability]")
    for i in range(start + 1, len(lines)):
        if lines[i].startswith("["):
            break
        if lines[i].split("=")[0].strip() == "clips":
            lines[i] = 'clips = ["no_such_clip"]'
    text = "\n".join(lines) + "\n"
    suite = tmp_path / "bad.toml"
    suite.write_text(text)
    code = cli.main(["eval", str(suite), "--policy", "test:stand", "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2 and "'no_such_clip' is not in the motion library" in err, err
    metrics = tmp_path / "out" / "metrics.csv"
    assert not metrics.exists() or len(metrics.read_text().splitlines()) <= 1  # no episode ran


@pytest.mark.parametrize("extra", [["--width", "100000"], ["--width", "4000", "--height", "4000"], ["--fps", "inf"],
                                   ["--height", "0"]])
def test_replay_render_sizes_are_checked_before_anything(extra, tmp_path, capsys) -> None:
    """--width 100000 used to end in an OpenGL message telling the user to install EGL."""
    code = cli.main(["replay", str(tmp_path / "missing.mcap"), "--out", str(tmp_path / "v.mp4"), *extra])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "missing.mcap" not in err and ("limit" in err or "minimum" in err
                                                                                  or "finite" in err), err
