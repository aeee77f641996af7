"""Foot locking of the retargeting targets and the frame-by-frame warm start."""

from __future__ import annotations

import numpy as np
import pytest

from lwbc.motion.build import build_motion_library
from lwbc.motion.builtin import builtin_motions
from lwbc.motion.check import FeasibilityChecker
from lwbc.motion.footlock import lock_stance_feet, standing_runs
from lwbc.motion.warmstart import frame_targets, max_joint_step


def test_standing_runs_are_found() -> None:
    """Runs of standing frames, single frames dropped."""
    standing = np.array([0, 1, 1, 1, 0, 1, 0, 1, 1], dtype=bool)
    assert standing_runs(standing) == [(1, 4), (7, 9)]


def test_a_drifting_stance_target_is_held_and_the_swing_joins_it_smoothly() -> None:
    """A target that drifts 2 cm while its foot stands is held at the run's median; the frames
    around the run move by a smoothly fading correction, never a jump."""
    t = np.arange(60)
    xy = np.zeros((60, 2))
    xy[:, 0] = np.where(t < 20, 0.02 * t, 0.4) + np.where((t >= 20) & (t < 40), 0.001 * (t - 20), 0.0)
    xy[40:, 0] = 0.42 + 0.02 * (t[40:] - 40)
    standing = (t >= 20) & (t < 40)
    out = lock_stance_feet(xy, standing)
    assert np.ptp(out[20:40, 0]) == 0.0 and out[25, 0] == pytest.approx(np.median(xy[20:40, 0]))
    assert np.abs(np.diff(out[:, 0])).max() < 0.025  # the 1 cm correction fades over 4 frames: no jump
    assert np.allclose(out[:15], xy[:15]) and np.allclose(out[45:], xy[45:])


def test_a_still_target_is_left_exactly_as_it_is() -> None:
    """Locking must not touch a target that already stands still (the built-in library's)."""
    xy = np.r_[np.linspace(0.0, 0.3, 10), np.full(15, 0.3), np.linspace(0.3, 0.6, 10)][:, None] * [1.0, 0.5]
    standing = np.zeros(35, dtype=bool)
    standing[10:25] = True
    assert np.array_equal(lock_stance_feet(xy, standing), xy)


def test_frame_targets_slice_every_per_frame_array() -> None:
    """The warm start solves single frames: every (T, ...) target array is sliced, nothing else."""
    from lwbc.motion.retarget import G1Retargeter
    from lwbc.motion.scaling import make_targets

    motion = builtin_motions()[0]
    rt = G1Retargeter()
    targets = make_targets(motion.joints_w[:20], rt.skeleton, "x", 50.0)
    one = frame_targets(targets, np.array([7]))
    assert one.num_frames == 1 and np.array_equal(one.pos_w[0], targets.pos_w[7])
    assert one.scale == targets.scale and np.array_equal(one.pos_gain[0], targets.pos_gain[7])
    assert max_joint_step(np.zeros((3, 9))) == 0.0


def test_raised_arms_do_not_flip_the_shoulder() -> None:
    """Raising the arms overhead must keep one arm branch: no joint faster than 8 rad/s, no limit
    reached (the shoulder used to swing round its yaw limit at 17.7 rad/s while the hand stood still)."""
    motions = [m for m in builtin_motions() if m.name in ("raise_right_arm", "raise_both_arms")]
    library, failures = build_motion_library(motions, progress=False, check=False)
    assert not failures
    checker = FeasibilityChecker(27)
    for clip in library.clips:
        report = checker.check_clip(clip)
        assert report["peak_joint_speed_rad_per_s"] < 8.0 and report["near_limit_share"] < 0.05, clip.name
        assert np.abs(np.diff(clip.joint_pos, axis=0)).max() < 0.12
