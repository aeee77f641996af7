"""Generalisation suites: every unseen command's expected clip is checked against the library up front."""

from __future__ import annotations

import pytest

from lwbc.errors import LwbcError
from lwbc.eval import evaluate as eval_cli
from lwbc.cli.eval import run_eval
from lwbc.eval.generalization import SHOWN_CLIPS, check_command_table, valid_clips_text

NAMES = ["stand_wave", "sway", "walk_forward"]
SUITE = """format_version = 1
name = "gen"
[episodes]
length_s = 0.2
[generalization]
commands = [["similar", "walk_forwrd", "walk slowly"], ["moderate", "sway", "rock gently"],
            ["different", "moonwalk", "do the moonwalk"]]
length_s = 0.2
"""


def test_every_unknown_clip_is_named_once_with_the_valid_names() -> None:
    """One error for all bad rows: each clip with its command (and the nearest valid name), then the clips."""
    table = (("similar", "walk_forwrd", "walk slowly"), ("moderate", "sway", "rock"),
             ("different", "moonwalk", "do the moonwalk"), ("similar", "moonwalk", "slide backwards"))
    with pytest.raises(LwbcError) as caught:
        check_command_table(table, NAMES, "s.toml")
    assert str(caught.value) == (
        "s.toml: [generalization] expected clips 'walk_forwrd' (command 'walk slowly'; did you mean "
        "'walk_forward'?), 'moonwalk' (command 'do the moonwalk') are not in the motion library; "
        "valid clips: stand_wave, sway, walk_forward")


def test_a_known_clip_with_an_unknown_family_is_refused_and_a_good_table_passes() -> None:
    with pytest.raises(LwbcError, match="command 'rock': unknown command family 'rocking'"):
        check_command_table((("moderate", "sway", "rock", "rocking"),), NAMES, "s.toml")
    with pytest.raises(LwbcError, match="needs commands"):
        check_command_table((), NAMES, "s.toml")
    check_command_table((("similar", "walk_forward", "go"), ("moderate", "sway", "rock", "sway")), NAMES, "s")


def test_a_large_library_lists_its_first_clips_and_its_size() -> None:
    names = [f"clip_{i:03d}" for i in range(100)]
    text = valid_clips_text(names)
    assert text.count("clip_") == SHOWN_CLIPS and text.endswith("(100 in all; lwbc motion info LIB lists them)")


@pytest.mark.parametrize("from_file", [False, True])
def test_lwbc_eval_refuses_before_loading_the_policy_or_running_an_episode(from_file, tmp_path, library_path,
                                                                         student_ckpt, monkeypatch) -> None:
    """The suite's table and a --commands table are checked before the (slow) student load and the
    tracking episodes; the result folder is not even created."""
    suite = tmp_path / "gen.toml"
    suite.write_text(SUITE)
    commands = None
    if from_file:
        suite.write_text(SUITE.split("commands = [")[0] + "length_s = 0.2\n")
        commands = tmp_path / "unseen.txt"
        commands.write_text("similar, sway, rock gently\nmoderate, moonwalk, do the moonwalk\n")

    def no_load(spec: str):
        raise AssertionError("the policy was loaded before the suite was checked")

    monkeypatch.setattr(eval_cli, "load_eval_policy", no_load)
    with pytest.raises(LwbcError) as caught:
        run_eval(str(suite), [str(student_ckpt)], out=str(tmp_path / "out"), motions=str(library_path),
                 commands=None if commands is None else str(commands))
    where = str(commands) if from_file else str(suite)
    assert str(caught.value).startswith(f"{where}: [generalization] ") and "'moonwalk'" in str(caught.value)
    assert "valid clips: stand_wave, sway" in str(caught.value)
    assert not (tmp_path / "out").exists()


def test_a_missing_checkpoint_is_still_named_before_anything_else(tmp_path, library_path) -> None:
    suite = tmp_path / "gen.toml"
    suite.write_text(SUITE)
    with pytest.raises(LwbcError, match="nope.pt: checkpoint file not found"):
        run_eval(str(suite), [str(tmp_path / "nope.pt")], out=str(tmp_path / "o"), motions=str(library_path))
    with pytest.raises(LwbcError, match="unknown test policy 'test:nope'"):
        run_eval(str(suite), ["test:nope"], out=str(tmp_path / "o"), motions=str(library_path))
