"""Command fidelity kernels: signatures of synthetic and reference trajectories, checks that must fail."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lwbc.errors import LwbcError
from lwbc.eval import fidelity as F
from lwbc.eval.command_fidelity import clip_signature

DT = 0.02
REFERENCE_CLIPS = ("stand_still", "walk_forward", "walk_forward_slow", "walk_backward", "turn_left", "turn_right",
                   "squat", "wave_right_hand", "side_step_left")


def motion(seconds: float = 4.0, fwd_m_per_s: float = 0.0, left_m_per_s: float = 0.0, yaw_deg_per_s: float = 0.0,
           step_hz: float = 0.0, start_yaw_deg: float = 0.0, right_hand_up_m: float = 0.0,
           squat_m: float = 0.0) -> dict[str, np.ndarray]:
    """A synthetic G1-sized motion: pelvis 0.78 m, hands 0.15 m below it, feet alternating lifts of 5 cm."""
    t = np.arange(int(round(seconds / DT)) + 1) * DT
    yaw0 = math.radians(start_yaw_deg)
    heading = np.array([math.cos(yaw0), math.sin(yaw0)])
    left_dir = np.array([-heading[1], heading[0]])
    pelvis = np.zeros((len(t), 3))
    pelvis[:, :2] = t[:, None] * (fwd_m_per_s * heading + left_m_per_s * left_dir)
    pelvis[:, 2] = 0.78 - squat_m * np.sin(np.pi * t / seconds) ** 2
    yaw = yaw0 + np.radians(yaw_deg_per_s) * t
    quat = np.stack([np.cos(yaw / 2), 0 * yaw, 0 * yaw, np.sin(yaw / 2)], axis=1)
    hands = np.repeat(pelvis[:, None, :], 2, axis=1) + np.array([0.0, 0.0, -0.15])
    hands[:, 1, 2] += right_hand_up_m * np.clip(np.sin(np.pi * t / seconds) * 2.0, 0.0, 1.0)
    feet = np.repeat(pelvis[:, None, :], 2, axis=1)
    feet[:, :, 2] = 0.0
    if step_hz > 0:
        phase = np.sin(2 * np.pi * step_hz / 2 * t)  # one foot lifts on each half cycle
        feet[:, 0, 2] = 0.05 * np.clip(phase, 0.0, None)
        feet[:, 1, 2] = 0.05 * np.clip(-phase, 0.0, None)
    return {"pelvis_pos_w": pelvis, "pelvis_quat_wxyz": quat, "hand_pos_w": hands, "foot_pos_w": feet}


def sig(**kw: float) -> F.Signature:
    return F.compute_signature(dt_s=DT, **motion(**kw))


@pytest.fixture(scope="module")
def clips() -> dict:
    """A few built-in clips retargeted to the G1 (about 2 s)."""
    from lwbc.motion.build import build_motion_library
    from lwbc.motion.builtin import builtin_motions

    library, failures = build_motion_library([m for m in builtin_motions() if m.name in REFERENCE_CLIPS],
                                             progress=False)
    assert library is not None and not failures
    return {c.name: c for c in library.clips}


def score(rollout: F.Signature, family: str, clips: dict, frames: int) -> F.Fidelity:
    spec = F.FAMILIES[family]
    refs = {c: clip_signature(clips[c], frames, DT) for c in spec.clips if c in clips}
    return F.best_match(rollout, refs, spec.checks)


def failed(fid: F.Fidelity) -> set[str]:
    return {c.name for c in fid.checks if c.applicable and not c.passed}


def test_signature_travel_is_measured_in_the_start_heading_frame() -> None:
    """Facing +y (yaw 90 deg), moving +y in the world is forward travel, not leftward."""
    s = sig(seconds=2.0, fwd_m_per_s=1.0, start_yaw_deg=90.0)
    assert s.travel_fwd_m == pytest.approx(2.0) and s.travel_left_m == pytest.approx(0.0, abs=1e-9)
    assert s.speed_m_per_s == pytest.approx(1.0) and s.duration_s == pytest.approx(2.0)


def test_yaw_change_is_unwrapped() -> None:
    """Turning 200 deg to the left is +200, not the wrapped -160."""
    assert sig(seconds=2.0, yaw_deg_per_s=100.0).yaw_change_deg == pytest.approx(200.0)


def test_stepping_counts_touchdowns_per_second() -> None:
    """Feet lifting alternately at 2 steps/s give about 2 touchdowns per second; flat feet give none."""
    assert sig(seconds=4.0, step_hz=2.0).touchdowns_per_s == pytest.approx(2.0, abs=0.3)
    assert sig(seconds=4.0).touchdowns_per_s == 0.0


def test_contact_hysteresis_ignores_millimetre_chatter() -> None:
    """A foot wobbling between 1.2 and 1.8 cm never leaves contact; a 5 cm lift and return is one touchdown."""
    chatter = np.tile([0.012, 0.018], 50)[:, None]
    assert F.count_touchdowns(F.detect_foot_contacts(chatter)) == 0
    lift = np.concatenate([np.zeros(5), np.full(5, 0.05), np.zeros(5)])[:, None]
    assert F.count_touchdowns(F.detect_foot_contacts(lift)) == 1


def test_hands_and_pelvis_features() -> None:
    """A raised right hand and a squat show in the hand height and the pelvis dip."""
    s = sig(right_hand_up_m=0.8, squat_m=0.2)
    assert s.right_hand_height_m == pytest.approx(0.65, abs=0.01) and s.left_hand_height_m == pytest.approx(-0.15)
    assert s.pelvis_dip_m == pytest.approx(0.2, abs=0.01) and s.pelvis_rise_m == pytest.approx(0.0, abs=1e-9)


def test_score_rule_is_one_at_zero_error_half_at_tolerance_zero_at_twice() -> None:
    """The documented score: max(0, 1 - e / (2 tau)); pass iff e <= tau."""
    ref = sig(seconds=4.0, yaw_deg_per_s=22.5)  # +90 deg: tolerance 45 deg
    for rate, expect_score, expect_pass in ((22.5, 1.0, True), (11.25, 0.5, True), (0.0, 0.0, False)):
        check = F.run_check("yaw_change", sig(seconds=4.0, yaw_deg_per_s=rate), ref)
        assert check.score == pytest.approx(expect_score) and check.passed is expect_pass


def test_reference_clips_pass_their_own_family_with_fidelity_one(clips: dict) -> None:
    """A correct trajectory (the reference clip's own data) passes with fidelity 1."""
    for family in ("walk_forward", "walk_backward", "turn_left", "turn_right", "stand_still", "squat",
                   "wave_right_hand", "side_step_left"):
        for name in F.FAMILIES[family].clips:
            if name in clips:
                fid = score(clip_signature(clips[name], 200, DT), family, clips, 200)
                assert fid.passed and fid.command_fidelity == pytest.approx(1.0), (family, name, failed(fid))


def test_standing_still_fails_walk_forward_and_turn_left(clips: dict) -> None:
    """The stand_still clip's data, given "walk forward" or "turn left", fails on travel / yaw."""
    stand = clip_signature(clips["stand_still"], 200, DT)
    walk = score(stand, "walk_forward", clips, 200)
    assert not walk.passed and {"travel_direction", "travel_distance", "stepping"} <= failed(walk)
    turn = score(stand, "turn_left", clips, 200)
    assert not turn.passed and "yaw_change" in failed(turn) and turn.command_fidelity < 0.5


def test_walking_backward_fails_walk_forward(clips: dict) -> None:
    """Travelling the wrong way fails the direction and distance checks, however well it steps."""
    fid = score(clip_signature(clips["walk_backward"], 200, DT), "walk_forward", clips, 200)
    assert not fid.passed and {"travel_direction", "travel_distance"} <= failed(fid)


def test_turning_right_fails_turn_left(clips: dict) -> None:
    """A right turn given "turn left" fails on yaw (sign), and vice versa."""
    right = score(clip_signature(clips["turn_right"], 150, DT), "turn_left", clips, 150)
    left = score(clip_signature(clips["turn_left"], 150, DT), "turn_right", clips, 150)
    assert "yaw_change" in failed(right) and "yaw_change" in failed(left)
    assert not right.passed and not left.passed


def test_side_step_is_not_a_forward_walk(clips: dict) -> None:
    """Travelling left at walking pace is not "walk forward" (direction 90 deg off)."""
    fid = score(clip_signature(clips["side_step_left"], 200, DT), "walk_forward", clips, 200)
    assert "travel_direction" in failed(fid)


def test_a_sliding_robot_does_not_step(clips: dict) -> None:
    """Covering the walk's distance without lifting a foot fails the stepping check only."""
    ref = clip_signature(clips["walk_forward"], 200, DT)
    slide = sig(seconds=199 * DT, fwd_m_per_s=ref.travel_fwd_m / (199 * DT))
    fid = score(slide, "walk_forward", clips, 200)
    assert failed(fid) == {"stepping"}


def test_synthetic_forward_walk_passes(clips: dict) -> None:
    """Walking forward at the reference's pace with steps passes, though the trajectory is not the clip's."""
    ref = clip_signature(clips["walk_forward"], 200, DT)
    walk = sig(seconds=199 * DT, fwd_m_per_s=ref.travel_fwd_m / (199 * DT), step_hz=ref.touchdowns_per_s)
    fid = score(walk, "walk_forward", clips, 200)
    assert fid.passed and fid.command_fidelity > 0.9


def test_squat_and_wave_need_their_body_part(clips: dict) -> None:
    """Standing through "squat" fails the pelvis dip; through "wave the right hand" the right hand."""
    stand = clip_signature(clips["stand_still"], 250, DT)
    assert "pelvis_dip" in failed(score(stand, "squat", clips, 250))
    assert failed(score(stand, "wave_right_hand", clips, 250)) == {"right_hand"}


def test_a_fall_fails_upright() -> None:
    """Falling in any frame fails the upright check whatever else matches."""
    m = motion(seconds=2.0)
    fallen = np.zeros(len(m["pelvis_pos_w"]), bool)
    fallen[-10:] = True
    s = F.compute_signature(dt_s=DT, fallen=fallen, **m)
    check = F.run_check("upright", s, sig(seconds=2.0))
    assert not check.passed and check.score == pytest.approx(0.5 * (1 - 10 / len(fallen)))


def test_travel_checks_do_not_apply_to_a_reference_that_stands() -> None:
    """Without reference travel there is no direction: the checks are marked not applicable and left out."""
    fid = F.compare_signatures(sig(seconds=2.0, fwd_m_per_s=0.5), sig(seconds=2.0),
                               ("upright", "travel_direction", "travel_distance"))
    assert [c.applicable for c in fid.checks] == [True, False, False] and fid.passed
    assert math.isnan(fid.check_passes()["travel_direction"])


def test_family_table_names_builtin_clips_and_known_checks() -> None:
    """Every family lists built-in clips and valid check names; each clip belongs to at most one family."""
    from lwbc.motion.builtin import builtin_motion_names

    names = set(builtin_motion_names())
    seen: list[str] = []
    for family, spec in F.FAMILIES.items():
        assert set(spec.clips) <= names, family
        assert set(spec.checks) <= set(F.ALL_CHECKS) and "upright" in spec.checks, family
        seen += spec.clips
    assert len(seen) == len(set(seen))
    assert F.family_of_clip("walk_forward_slow") == "walk_forward" and F.family_of_clip("14_07") == "14_07"


def test_unknown_family_names_the_valid_ones() -> None:
    """A misspelt family is refused with the list; a library clip works as its own family."""
    with pytest.raises(LwbcError, match="unknown command family 'walk_forwards'.*walk_forward"):
        F.family_spec("walk_forwards")
    assert F.family_spec("14_07", ["14_07"]).checks == F.ALL_CHECKS


def test_signature_rejects_mismatched_arrays() -> None:
    """Arrays of different lengths are one clear error, not a broadcast."""
    m = motion(seconds=1.0)
    m["hand_pos_w"] = m["hand_pos_w"][:-1]
    with pytest.raises(LwbcError, match="behaviour signature"):
        F.compute_signature(dt_s=DT, **m)


@pytest.mark.slow
def test_builtin_clips_pass_their_own_family_and_standing_passes_no_other() -> None:
    """Over 4 s every built-in clip passes its own family; standing still passes only stand_still; no clip
    passes more than three families (the table separates behaviours rather than accepting anything)."""
    from lwbc.eval.command_fidelity import ReferenceSignatures
    from lwbc.train.run import resolve_motions

    library, _ = resolve_motions("builtin")
    refs = ReferenceSignatures(library)
    for clip in library:
        s = clip_signature(clip, 200, DT)
        passes = {f for f in F.FAMILIES if (fid := refs.score(f, s, 200, DT)) is not None and fid.passed}
        assert F.family_of_clip(clip.name) in passes, clip.name
        assert len(passes) <= 3, (clip.name, passes)
        if clip.name == "stand_still":
            assert passes == {"stand_still"}


def test_fidelity_is_the_worst_check_and_half_marks_the_pass() -> None:
    """One aspect missed entirely (no turn) gives fidelity 0 however well the rest matches; >= 0.5 iff passed."""
    ref = sig(seconds=4.0, yaw_deg_per_s=22.5, step_hz=1.5)
    for rollout in (sig(seconds=4.0, step_hz=1.5), sig(seconds=4.0, yaw_deg_per_s=15.0, step_hz=1.5), ref):
        fid = F.compare_signatures(rollout, ref, F.TURNING)
        assert fid.command_fidelity == pytest.approx(min(c.score for c in fid.checks))
        assert (fid.command_fidelity >= 0.5) is fid.passed
    assert F.compare_signatures(sig(seconds=4.0, step_hz=1.5), ref, F.TURNING).command_fidelity == 0.0
