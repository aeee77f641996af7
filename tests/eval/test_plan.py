"""Timed command plans: the paper's '(text): (seconds)' lines, strict errors with line numbers."""

from __future__ import annotations

import io

import numpy as np
import pytest

from lwbc.errors import LwbcError
from lwbc.eval.plan import parse_plan, parse_plan_line, read_plan

PAPER_PLAN = '"A person walks forward briskly then stops: 4.0"\n"A man waves his right hand: 5.0"\n'


def test_paper_plan_parses_to_texts_and_durations() -> None:
    """The paper's own LLM output (quoted lines) must run unchanged."""
    plan = parse_plan(PAPER_PLAN)
    texts = [c.text for c in plan.commands]
    assert texts == ["A person walks forward briskly then stops", "A man waves his right hand"]
    assert [c.duration_s for c in plan.commands] == [4.0, 5.0]
    assert plan.duration_s == 9.0


def test_last_colon_separates_text_from_duration() -> None:
    """Commands may contain colons themselves; only the last one ends the text."""
    cmd = parse_plan_line("Step 1: walk forward: 2.5", 1)
    assert cmd is not None and cmd.text == "Step 1: walk forward" and cmd.duration_s == 2.5


def test_parentheses_are_optional_and_inner_ones_kept() -> None:
    """'(text): (seconds)' is the documented template; parentheses inside the text must survive."""
    a = parse_plan_line("(A man waves his right hand): (5.0)", 1)
    b = parse_plan_line("(walk) then (wave): 1", 2)
    assert a is not None and (a.text, a.duration_s) == ("A man waves his right hand", 5.0)
    assert b is not None and b.text == "(walk) then (wave)"


@pytest.mark.parametrize("duration", ["4", "4.0", "4s", "4.0 s", "4 sec", "4 seconds", "(4.0)"])
def test_duration_forms_accepted(duration: str) -> None:
    """LLMs write durations with or without a seconds unit; all mean the same time."""
    cmd = parse_plan_line(f"walk forward: {duration}", 1)
    assert cmd is not None and cmd.duration_s == 4.0


def test_blank_lines_comments_and_bullets_skipped_with_line_numbers_kept() -> None:
    """Error messages and metadata point at the real line of the file."""
    plan = parse_plan("# greeting plan\n\n- walk forward: 1\n  * wave: 2\n")
    assert [(c.text, c.line) for c in plan.commands] == [("walk forward", 3), ("wave", 4)]


@pytest.mark.parametrize(("line", "needle"), [
    (": 4.0", "empty command"),
    ("  (): 4.0", "empty command"),
    ("walk forward 4.0", "no ':'"),
    ("walk forward: fast", "not a number"),
    ("walk forward: 0", "positive"),
    ("walk forward: -2.0", "positive"),
    ("walk forward: inf", "not a number"),
])
def test_bad_line_names_source_and_line_number(line: str, needle: str) -> None:
    """A bad plan line must be reported once, with the file and line to fix."""
    with pytest.raises(LwbcError, match=rf"plan.txt:3: .*{needle}"):
        parse_plan(f"walk: 1\n# ok\n{line}\n", "plan.txt")


def test_empty_plan_rejected() -> None:
    """A plan of only comments would run for zero seconds: refuse it with the expected format."""
    with pytest.raises(LwbcError, match="no commands.*<text command>: <seconds>"):
        parse_plan("# nothing\n\n", "empty.txt")


def test_read_plan_from_stdin_dash() -> None:
    """`lwbc run --policy P -` reads the plan an LLM pipes in."""
    plan = read_plan("-", stdin=io.StringIO("wave: 2\n"))
    assert plan.source == "<stdin>" and plan.commands[0].text == "wave"


def test_read_plan_file_and_missing_file(tmp_path) -> None:
    """Plans come from files; a wrong path gets a clear message instead of a traceback."""
    path = tmp_path / "p.txt"
    path.write_text(PAPER_PLAN, encoding="utf-8")
    assert len(read_plan(str(path)).commands) == 2
    with pytest.raises(LwbcError, match="plan file not found"):
        read_plan(str(tmp_path / "missing.txt"))


def test_command_index_follows_cumulative_start_times() -> None:
    """Commands switch at the summed durations, and the last one holds past the end."""
    plan = parse_plan("a: 4\nb: 5\nc: 1\n")
    np.testing.assert_allclose(plan.start_times_s, [0.0, 4.0, 9.0])
    idx = plan.command_index_at(np.array([0.0, 3.99, 4.0, 8.99, 9.0, 50.0]))
    assert idx.tolist() == [0, 0, 1, 1, 2, 2]


def test_family_prefix_names_the_family_and_leaves_the_text() -> None:
    """'[turn_left] spin: 3' runs the text 'spin' and scores it as turn_left; without a prefix no family."""
    plan = parse_plan('[turn_left] spin to face the door: 3\n- [ walk_forward ] "go": 2\nwave: 1\n')
    assert [(c.text, c.family) for c in plan.commands] == [("spin to face the door", "turn_left"),
                                                          ("go", "walk_forward"), ("wave", "")]
    assert plan.to_dict()["commands"][0]["family"] == "turn_left" and "family" not in plan.to_dict()["commands"][2]
    assert parse_plan_line("[a b] walk: 1", 1).text == "[a b] walk"  # not a family name: part of the text
