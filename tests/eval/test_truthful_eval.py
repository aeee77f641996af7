"""The success rule's own regression tests on the built-in clips, pushes that happen, failure records."""

from dataclasses import replace

import numpy as np
import pandas as pd
import pytest

from lwbc.errors import LwbcError
from lwbc.eval.policies import HomePolicy, KinematicPolicy, StillPolicy, load_eval_policy
from lwbc.eval.results import CSV_COLUMNS, read_metrics_csv
from lwbc.eval.runner import make_eval_task_cfg, plan_episodes, run_batch
from lwbc.eval.suite import load_suite, parse_suite
from lwbc.sim.randomization import make_randomization_cfg

QUIET = ('format_version = 1\nname = "t"\n[episodes]\nclips = [{clips}]\nseeds = 1\n[perturbations]\n'
         'randomization = false\npushes = false\n[metrics]\nnames = ["success", "keypoint_error_mm", '
         '"keypoint_error_max_mm", "root_yaw_error_max_deg", "push_count"]\n')
TURNING_AND_TRAVELLING = ("turn_left", "turn_right", "turn_around", "walk_forward", "side_step_left")


@pytest.fixture(scope="module")
def builtin_clips() -> list:
    """The built-in library, retargeted once (cached between runs)."""
    from lwbc.train.run import resolve_motions

    return resolve_motions("builtin")[0]


def _run(policy: str, clips: list, names: tuple[str, ...] | None = None) -> dict:
    listed = ", ".join(f'"{n}"' for n in names) if names else ""
    suite = parse_suite(QUIET.format(clips=listed))
    return {e.clip: (steps, failure, m)
            for e, steps, failure, m in run_batch(suite, clips, load_eval_policy(policy),
                                                  plan_episodes(suite, clips, 0.02), seed=0)}


def test_standing_still_fails_every_turn_and_walk(builtin_clips) -> None:
    """A robot holding its home pose must not pass a turn, a walk or a side step (the old rule passed them)."""
    ended = _run("test:stand", builtin_clips, TURNING_AND_TRAVELLING)
    for clip in TURNING_AND_TRAVELLING:
        steps, failure, m = ended[clip]
        assert m["success"] == 0.0 and failure.reason in ("heading lost", "lost tracking"), (clip, failure)
        assert failure.time_s == pytest.approx(steps * 0.02)
    assert ended["turn_left"][1].reason == "heading lost"
    assert ended["walk_forward"][1].reason == "lost tracking"


def test_standing_still_passes_standing(builtin_clips) -> None:
    """The same controller on stand_still breaches nothing: the rule is not failing everything."""
    steps, failure, m = _run("test:stand", builtin_clips, ("stand_still",))["stand_still"]
    assert not failure and m["success"] == 1.0


@pytest.fixture(scope="module")
def kinematic_tracking(builtin_clips) -> dict:
    """test:kinematic through the shipped tracking suite (randomisation and pushes on, one seed)."""
    suite = load_suite("tracking")
    suite = replace(suite, episodes=replace(suite.episodes, seeds=1))
    episodes = plan_episodes(suite, builtin_clips, 0.02)
    assert min(e.steps for e in episodes) * 0.02 >= 2.0  # every built-in clip lasts at least 2 s
    return {e.clip: (steps, failure, m) for e, steps, failure, m in
            run_batch(suite, builtin_clips, load_eval_policy("test:kinematic"), episodes, seed=0)}


def _largest_turn_deg_and_travel_m(clip) -> tuple[float, float]:
    """How far the clip's own root turns (deg) and travels (m) from its first frame."""
    from lwbc.math import yaw_of_quat

    yaw = np.unwrap(yaw_of_quat(clip.root_quat_wxyz))
    travel = np.linalg.norm(clip.root_pos_w[:, :2] - clip.root_pos_w[:1, :2], axis=1)
    return float(np.rad2deg(np.abs(yaw - yaw[0]).max())), float(travel.max())


def test_standing_still_under_pushes_fails_every_turn_and_walk_for_the_right_reason(builtin_clips) -> None:
    """The shipped tracking suite (randomisation and pushes on): test:stand fails every built-in clip that
    turns more than 50 deg or travels more than 0.6 m ("heading lost" or "lost tracking", never a fall) and
    passes every clip that turns less than 40 deg and travels less than 0.4 m (margins around the rule's
    45 deg and 0.5 m, so that no clip decides the test by sitting on a threshold)."""
    suite = load_suite("tracking")
    suite = replace(suite, episodes=replace(suite.episodes, seeds=1))
    ended = {e.clip: (steps, failure, m) for e, steps, failure, m in
             run_batch(suite, builtin_clips, load_eval_policy("test:stand"), plan_episodes(suite, builtin_clips, 0.02),
                       seed=0)}
    moving = still = 0
    for clip in builtin_clips:
        turn_deg, travel_m = _largest_turn_deg_and_travel_m(clip)
        steps, failure, m = ended[clip.name]
        assert m["push_count"] >= 1, clip.name
        if turn_deg > 50.0 or travel_m > 0.6:
            moving += 1
            assert m["success"] == 0.0 and failure.reason in ("heading lost", "lost tracking"), (clip.name, failure)
            assert m["motion_quality_clip"] < m["motion_quality"], clip.name  # the frames it never reached score 0
            if travel_m < 0.4:
                assert failure.reason == "heading lost", clip.name
        elif turn_deg < 40.0 and travel_m < 0.4:
            still += 1
            assert not failure and m["success"] == 1.0, (clip.name, failure)
    assert moving >= 10 and still >= 10  # turns, walks and runs; arm motions, squats, kicks and standing


def test_do_nothing_pd_controller_is_not_a_standing_robot(builtin_clips) -> None:
    """test:home (PD at home) is dynamic: under the tracking suite's randomised resets it goes down, which is
    why the rule's standing regression uses test:stand."""
    suite = load_suite("tracking")
    suite = replace(suite, episodes=replace(suite.episodes, seeds=1, clips=("stand_still",)))
    (_, _, failure, m), = run_batch(suite, builtin_clips, load_eval_policy("test:home"),
                                    plan_episodes(suite, builtin_clips, 0.02), seed=0)
    assert m["success"] == 0.0 and failure.reason in ("fall", "heading lost", "lost tracking")


def test_kinematic_playback_succeeds_on_every_clip_within_5_mm(builtin_clips, kinematic_tracking) -> None:
    """State set to the reference every step: every built-in clip succeeds with keypoint error < 5 mm."""
    assert set(kinematic_tracking) == {c.name for c in builtin_clips}
    for clip, (_steps, failure, m) in kinematic_tracking.items():
        assert not failure and m["success"] == 1.0, (clip, failure)
        assert m["keypoint_error_max_mm"] < 5.0 and m["root_yaw_error_max_deg"] < 0.1, clip
        assert m["motion_quality_clip"] == pytest.approx(m["motion_quality"]), clip


def test_tracking_suite_pushes_every_episode_of_two_seconds(kinematic_tracking) -> None:
    """Under the shipped tracking suite every episode (all >= 2 s) receives at least one push."""
    for clip, (steps, _, m) in kinematic_tracking.items():
        assert steps * 0.02 >= 2.0 and m["push_count"] >= 1, clip
        assert m["push_count"] <= steps * 0.02 / 1.0 + 1  # at most one per second (interval 1-2 s)


def test_test_policy_names() -> None:
    """test:stand is PD at home with the pelvis on a stand, test:home the same on a free robot; an unknown name lists the valid ones."""
    assert type(load_eval_policy("test:home")) is HomePolicy
    assert type(load_eval_policy("test:stand")) is StillPolicy
    assert isinstance(load_eval_policy("test:kinematic"), KinematicPolicy)
    with pytest.raises(LwbcError, match="test:stand.*test:kinematic"):
        load_eval_policy("test:sit")


def test_training_terminations_never_end_an_evaluation_episode(eval_clips, monkeypatch) -> None:
    """Even a task that flags every step as terminated cannot shorten an episode: eval applies its own rule."""
    from lwbc.tasks.tracking import TrackingTask

    original = TrackingTask.step_targets

    def always_terminated(self, targets):  # type: ignore[no-untyped-def]
        result = original(self, targets)
        result.terminated[:] = True
        return result

    monkeypatch.setattr(TrackingTask, "step_targets", always_terminated)
    suite = parse_suite(QUIET.format(clips=""))
    episodes = plan_episodes(suite, eval_clips, 0.02)
    for e, steps, failure, m in run_batch(suite, eval_clips, load_eval_policy("test:reference"), episodes, 0):
        assert steps == e.steps and not failure and m["success"] == 1.0
    cfg = make_eval_task_cfg(2, 0, 1, make_randomization_cfg(enabled=False))
    assert cfg.max_keypoint_err_m == np.inf and not cfg.curriculum


def test_failures_are_written_and_old_files_still_load(tmp_path, builtin_clips, capsys) -> None:
    """metrics.csv records reason and time per failed episode; files without those columns still read."""
    from lwbc.eval.runner import run_suite

    suite = parse_suite(QUIET.format(clips='"turn_left", "stand_still"'))
    rows = run_suite(suite, builtin_clips, [load_eval_policy("test:stand")], tmp_path, resume=False)
    assert list(rows.columns) == list(CSV_COLUMNS)
    ends = rows.drop_duplicates("episode").set_index("clip")
    assert ends.loc["turn_left", "failure_reason"] == "heading lost" and ends.loc["turn_left", "terminated"]
    assert ends.loc["turn_left", "failure_time_s"] == pytest.approx(ends.loc["turn_left", "steps"] * 0.02)
    assert ends.loc["stand_still", "failure_reason"] == "" and np.isnan(ends.loc["stand_still", "failure_time_s"])
    written = pd.read_csv(tmp_path / "metrics.csv", keep_default_na=False)
    for keep in (11, 13):
        old = written[list(CSV_COLUMNS[:11]) + (list(CSV_COLUMNS[13:]) if keep == 13 else [])]
        path = tmp_path / f"old{keep}.csv"
        old.to_csv(path, index=False)
        back = read_metrics_csv(path).drop_duplicates("episode").set_index("clip")
        assert back.loc["turn_left", "failure_reason"] == "unknown"
        assert back.loc["stand_still", "failure_reason"] == ""


def test_summary_counts_failure_reasons() -> None:
    """summary.json's failure_reasons: episodes, successes, per reason the count and median time, per clip."""
    from lwbc.eval.evaluate import failure_counts

    rows = pd.DataFrame({"policy": "p", "episode": ["a#s0", "a#s0", "a#s1", "b#s0"], "item": ["a", "a", "a", "b"],
                         "metric": ["success", "keypoint_error_mm", "success", "success"],
                         "failure_reason": ["fall", "fall", "", "fall"], "failure_time_s": [1.0, 1.0, np.nan, 3.0]})
    counts = failure_counts(rows)
    assert counts["episodes"] == 3 and counts["succeeded"] == 1
    assert counts["fall"] == {"count": 2, "median_time_s": 2.0}
    assert counts["per_item"]["a"] == {"episodes": 2, "succeeded": 1, "fall": {"count": 1, "median_time_s": 1.0}}
