"""Command fidelity in the text-only experiments: suite families, rows next to the old metrics, failures."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from clipfactory import make_clip

from lwbc.errors import LwbcError
from lwbc.cli.eval import run_eval
from lwbc.eval.suite import parse_suite

HEAD = 'format_version = 1\nname = "f"\n'
SUITE = HEAD + """[episodes]
length_s = 0.1
clips = ["stand_still"]
[perturbations]
randomization = false
pushes = false
[metrics]
names = ["success"]
[generalization]
commands = [["similar", "walk_forward", "go forward", "walk_forward"], ["similar", "stand_still", "wait here"]]
length_s = 1.0
[interpolation]
command_a = "walk forward"
command_b = "stand still"
alphas = [0.0, 0.5, 1.0]
start_clip = "stand_still"
length_s = 0.6
family_b = "stand_still"
[transitions]
sequences = [["stand still", "walk forward"]]
families = [["stand_still", ""]]
hold_s = 0.6
window_s = 0.1
start_clip = "stand_still"
"""


def test_generalization_rows_take_an_optional_family_column() -> None:
    """Old three-column rows still parse; a fourth column names the family."""
    suite = parse_suite(HEAD + '[generalization]\ncommands = [["similar", "walk", "go"], ["similar", "walk", "go on", '
                               '"walk_forward"]]\n', "x.toml")
    assert suite.generalization.commands == (("similar", "walk", "go"), ("similar", "walk", "go on", "walk_forward"))
    with pytest.raises(LwbcError, match=r"x\.toml: \[generalization\] commands: each row is"):
        parse_suite(HEAD + '[generalization]\ncommands = [["similar", "walk", "go", "walk_forward", "x"]]\n', "x.toml")


def test_transition_families_must_match_the_sequences() -> None:
    """One family per command of every sequence, or none at all."""
    with pytest.raises(LwbcError, match=r"\[transitions\] families: one list per sequence"):
        parse_suite(HEAD + '[transitions]\nsequences = [["a", "b"]]\nfamilies = [["walk_forward"]]\n', "x.toml")
    ok = parse_suite(HEAD + '[transitions]\nsequences = [["a", "b"]]\nfamilies = [["walk_forward", ""]]\n', "x.toml")
    assert ok.transitions.families == (("walk_forward", ""),)


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory, student_ckpt: Path) -> Path:
    """The experiments on a library with a standing and a 1 m/s walking clip, for a random CVAE student."""
    from lwbc.motion.library import MotionLibrary
    from lwbc.robot.joints import JOINT_NAMES_27, KEYPOINT_NAMES

    root = tmp_path_factory.mktemp("fidelity")
    clips = (make_clip("stand_still", "easy", 2.0, 0.0, 0.0), make_clip("walk_forward", "easy", 2.0, 0.0, 0.0, 1.0))
    lib = MotionLibrary(num_dof=27, joint_names=tuple(JOINT_NAMES_27), keypoint_names=tuple(KEYPOINT_NAMES),
                        fps=50.0, clips=clips).save(root / "lib.npz")
    (root / "suite.toml").write_text(SUITE)
    assert run_eval(str(root / "suite.toml"), [str(student_ckpt)], out=str(root / "out"), motions=str(lib)) == 0
    return root / "out"


def values(rows: pd.DataFrame, episode_prefix: str, metric: str) -> np.ndarray:
    pick = rows["episode"].str.startswith(episode_prefix) & (rows["metric"] == metric)
    return rows.loc[pick, "value"].to_numpy(float)


def test_a_student_that_does_not_walk_fails_walk_forward(run: Path) -> None:
    """The random student cannot walk: started at the walking clip's first frame (with its 1 m/s) it falls
    or stops, so "go forward" (family walk_forward) must not pass, whatever distance the fall covers."""
    rows = pd.read_csv(run / "metrics.csv")
    gen = rows[rows["experiment"] == "generalization"]
    assert values(gen, "gen:go forward", "command_fidelity_pass").tolist() == [0.0]
    upright, distance = (values(gen, "gen:go forward", f"fidelity_{c}")[0] for c in ("upright", "travel_distance"))
    assert upright == 0.0 or distance == 0.0
    fidelity = values(gen, "gen:go forward", "command_fidelity")
    assert 0.0 <= fidelity[0] < 0.8
    # the three-column row took the family of its expected clip, with that family's checks
    assert np.isfinite(values(gen, "gen:wait here", "fidelity_left_hand")).all()
    assert set(gen["metric"]) >= {"motion_quality", "retrieval_accuracy", "success", "command_fidelity"}


def test_interpolation_scores_only_the_endpoints(run: Path) -> None:
    """Alpha 0 and 1 are commands a and b themselves; in between there is no family to score against."""
    rows = pd.read_csv(run / "metrics.csv")
    interp = rows[(rows["experiment"] == "interpolation") & (rows["metric"] == "command_fidelity")]
    assert sorted(interp["item"].str.split("=").str[1].unique()) == ["0.00", "1.00"]
    assert len(interp) == 4 and interp["value"].between(0, 1).all()  # latent and text, two endpoints


def test_transitions_score_every_hold(run: Path) -> None:
    """Each command's hold is scored with its family (given, or from the caption it matches)."""
    rows = pd.read_csv(run / "metrics.csv")
    trans = rows[rows["experiment"] == "transitions"]
    assert {"command_fidelity", "command_fidelity_pass", "jerk_ratio"} <= set(trans["metric"])
    art = np.load(run / "artifacts" / "cvae" / "transitions.npz")
    assert art["segment_family"].tolist() == [["stand_still", "walk_forward"]]
    assert art["segment_fidelity"].shape == (1, 2) and np.isfinite(art["segment_fidelity"]).all()
    assert art["segment_pass"][0, 1] == 0.0  # the random student does not walk off at 1 m/s


def test_report_shows_command_fidelity(run: Path) -> None:
    """The report gains a command fidelity table grouped by experiment and category."""
    from lwbc.analysis.report import build_report

    text = build_report(run).read_text()
    assert "## Command fidelity" in text and "| generalization |" in text and "| transitions |" in text


def test_unknown_family_in_a_suite_is_one_clear_error(tmp_path: Path, student_ckpt: Path, run: Path) -> None:
    """A misspelt family fails the run naming the command and the valid families."""
    (tmp_path / "s.toml").write_text(SUITE.replace('"go forward", "walk_forward"', '"go forward", "walk_forwrd"'))
    with pytest.raises(LwbcError, match="command 'go forward': unknown command family 'walk_forwrd'; valid: "):
        run_eval(str(tmp_path / "s.toml"), [str(student_ckpt)], out=str(tmp_path / "o"),
                 motions=str(run.parent / "lib.npz"))
