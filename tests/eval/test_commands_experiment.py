"""The `commands` experiment: every training caption as a text-only rollout, scored against its own clip."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pandas as pd
import pytest
from clipfactory import make_clip

from lwbc.errors import LwbcError
from lwbc.eval.commands import caption_plan, episode_id, planned_metrics, run_commands
from lwbc.eval.drive import no_perturbations
from lwbc.eval.policies import load_eval_policy
from lwbc.eval.suite import CommandsCfg, parse_suite

HEAD = 'format_version = 1\nname = "c"\n'


@pytest.fixture(scope="module")
def builtin_clips() -> list:
    """The built-in library (retargeted once, cached)."""
    from lwbc.train.run import resolve_motions

    return resolve_motions("builtin")[0]


def _by_clip(policy: str, clips: list) -> pd.DataFrame:
    rows = pd.DataFrame(run_commands(CommandsCfg(captions_per_clip=1, max_length_s=4.0), clips,
                                     load_eval_policy(policy), 0, no_perturbations()))
    return rows.pivot_table(index="clip", columns="metric", values="value")


def test_playback_passes_every_caption_and_a_robot_on_a_stand_fails_every_moving_one(builtin_clips) -> None:
    """Kinematic playback of each clip passes its own caption; test:stand passes only stand_still's.

    The wrong behaviour (standing) must fail every caption whose clip walks, turns, waves, squats,
    kicks, bows or jumps, each on the check a person would name."""
    played, stood = _by_clip("test:kinematic", builtin_clips), _by_clip("test:stand", builtin_clips)
    assert len(played) == len(builtin_clips) == len(stood)
    assert (played["command_fidelity_pass"] == 1.0).all() and (played["command_fidelity"] > 0.9).all()
    assert stood.loc["stand_still", "command_fidelity_pass"] == 1.0
    moving = stood.drop(index="stand_still")
    assert (moving["command_fidelity_pass"] == 0.0).all(), moving["command_fidelity_pass"]
    assert stood.loc["turn_left", "fidelity_yaw_change"] == 0.0
    assert stood.loc["walk_forward", "fidelity_travel_distance"] == 0.0
    assert stood.loc["raise_right_arm", "fidelity_right_hand"] == 0.0
    assert stood.loc["squat", "fidelity_pelvis_dip"] == 0.0


def test_plan_runs_every_caption_of_every_captioned_clip() -> None:
    """Seed-major, library order, all captions unless captions_per_clip caps them; silent clips skipped."""
    clips = [replace(make_clip("a", "easy", 1.0, 0.0, 0.0), captions=("one", "two")),
             replace(make_clip("b", "easy", 1.0, 0.0, 0.0), captions=())]
    assert caption_plan(CommandsCfg(seeds=2), clips) == [(0, 0, 0, "one"), (0, 0, 1, "two"), (1, 0, 0, "one"),
                                                         (1, 0, 1, "two")]
    assert caption_plan(CommandsCfg(captions_per_clip=1), clips) == [(0, 0, 0, "one")]
    assert {e for e, _ in planned_metrics(CommandsCfg(), clips)} == {episode_id("a", 0, 0), episode_id("a", 1, 0)}
    with pytest.raises(LwbcError, match=r"\[commands\] clips: clip 'zz' is not in the motion library"):
        caption_plan(CommandsCfg(clips=("zz",)), clips)
    with pytest.raises(LwbcError, match="no clip of the motion library has a caption"):
        caption_plan(CommandsCfg(clips=("b",)), clips)


def test_suite_table_parses_and_checks_its_values() -> None:
    """[commands] keys parse; a negative caption count or a zero length is one clear error."""
    suite = parse_suite(HEAD + '[commands]\nclips = ["walk"]\ncaptions_per_clip = 2\nmax_length_s = 3.0\n', "x.toml")
    assert suite.commands == CommandsCfg(clips=("walk",), captions_per_clip=2, max_length_s=3.0)
    assert ("[commands] clips", "walk") in suite.clip_references()
    with pytest.raises(LwbcError, match=r"\[commands\] captions_per_clip must be >= 0"):
        parse_suite(HEAD + "[commands]\ncaptions_per_clip = -1\n", "x.toml")
    with pytest.raises(LwbcError, match=r"\[commands\] max_length_s must be > 0"):
        parse_suite(HEAD + "[commands]\nmax_length_s = 0\n", "x.toml")


def test_students_run_it_in_a_suite_and_resume_skips_it(tmp_path: Path, student_ckpt: Path, library_path: Path) -> None:
    """`lwbc eval` runs [commands] for a student and a test controller, writes every planned row, and a
    resumed run leaves metrics.csv as it was."""
    from lwbc.cli.eval import run_eval

    (tmp_path / "s.toml").write_text(HEAD + '[episodes]\nclips = ["stand_wave"]\nlength_s = 0.1\n[perturbations]\n'
                                            'randomization = false\npushes = false\n[metrics]\nnames = ["success"]\n'
                                            '[commands]\nmax_length_s = 0.6\n')
    out = tmp_path / "out"
    assert run_eval(str(tmp_path / "s.toml"), [str(student_ckpt), "test:kinematic"], out=str(out),
                    motions=str(library_path)) == 0
    rows = pd.read_csv(out / "metrics.csv")
    mine = rows[rows["experiment"] == "commands"]
    assert set(mine["policy"]) == {"cvae", "test:kinematic"}
    played = mine[(mine["policy"] == "test:kinematic") & (mine["metric"] == "command_fidelity_pass")]
    assert len(played) == 2 and (played["value"] == 1.0).all()  # one caption per tiny clip, each played back
    before = (out / "metrics.csv").read_bytes()
    assert run_eval(str(tmp_path / "s.toml"), [str(student_ckpt), "test:kinematic"], out=str(out),
                    motions=str(library_path), resume=True) == 0
    assert (out / "metrics.csv").read_bytes() == before
