"""Metric kernels on synthetic trajectories with hand-computed values."""

import math

import numpy as np
import pytest

from lwbc.errors import LwbcError
from lwbc.eval import metrics as M


def _keypoints(t: int = 5, k: int = 7) -> np.ndarray:
    return np.random.default_rng(0).normal(size=(t, k, 3))


def test_motion_quality_perfect_tracking_is_one() -> None:
    """Identical trajectories must score the top of the (0, 1] range."""
    keypoint, q = _keypoints(), np.zeros((5, 27))
    assert M.compute_motion_quality(keypoint, keypoint, q, q) == pytest.approx(1.0)


def test_motion_quality_hand_computed() -> None:
    """1 m on one keypoint and 2 rad on one joint give 0.5 e^-1/2 + 0.5 e^-1 (the reward kernels)."""
    keypoint, q = _keypoints(), np.zeros((5, 27))
    keypoint_err, q_err = keypoint.copy(), q.copy()
    keypoint_err[:, 2, 0] += 1.0
    q_err[:, 4] += 2.0
    expected = 0.5 * math.exp(-0.5) + 0.5 * math.exp(-1.0)
    assert M.compute_motion_quality(keypoint_err, keypoint, q_err, q) == pytest.approx(expected)


def test_keypoint_error_in_millimetres() -> None:
    """A (3, 4, 0) cm offset on every keypoint is 50 mm."""
    keypoint = _keypoints()
    assert M.compute_keypoint_error_mm(keypoint + np.array([0.03, 0.04, 0.0]), keypoint) == pytest.approx(50.0)


def test_root_relative_error_ignores_whole_body_drift() -> None:
    """Shifting root and keypoints together is drift, not a pose error."""
    keypoint, root = _keypoints(), np.zeros((5, 3))
    shift = np.array([1.0, -2.0, 0.5])
    moved = M.compute_root_relative_keypoint_error_mm(keypoint + shift, keypoint, root + shift, root)
    assert moved == pytest.approx(0.0)
    assert M.compute_keypoint_error_mm(keypoint + shift, keypoint) > 2000


def test_joint_error_is_mean_absolute_radians() -> None:
    """Errors +0.2 and -0.4 on two of four joints average to 0.15 rad."""
    q = np.zeros((3, 4))
    err = q.copy()
    err[:, 0], err[:, 1] = 0.2, -0.4
    assert M.compute_joint_error_rad(err, q) == pytest.approx(0.15)


def test_quality_terms_name_the_half_that_is_lost() -> None:
    """Wrists 0.7 rad off with every keypoint on its reference: the keypoint term stays 1, the joint
    term and the quality fall, and the two terms rebuild the quality."""
    from lwbc.robot.joints import JOINT_NAMES_27

    keypoint = np.zeros((4, 7, 3))
    q_ref = np.zeros((4, 27))
    q = q_ref.copy()
    q[:, [JOINT_NAMES_27.index("left_wrist_yaw_joint"), JOINT_NAMES_27.index("right_wrist_yaw_joint")]] = 0.7
    keypoint_term, joint_term = M.compute_motion_quality_terms(keypoint, keypoint, q, q_ref)
    assert keypoint_term == 1.0
    assert joint_term == pytest.approx(math.exp(-2 * 0.49 / 4))
    quality = M.compute_motion_quality(keypoint, keypoint, q, q_ref)
    assert quality == pytest.approx(0.5 * keypoint_term + 0.5 * joint_term) and quality < 0.95


def test_quality_over_the_clip_ranks_a_robot_lost_early_below_one_that_tracks() -> None:
    """Perfect frames for the first fifth of a clip and then lost score 0.2 over the clip, below a
    policy at 0.7 over every frame; the paper's own quality ranks them the other way round."""
    lost_early = M.compute_motion_quality_over_clip(1.0, steps=50, planned_steps=250)
    tracked = M.compute_motion_quality_over_clip(0.7, steps=250, planned_steps=250)
    assert lost_early == pytest.approx(0.2) and tracked == pytest.approx(0.7) and lost_early < tracked
    assert M.compute_motion_quality_over_clip(0.7, steps=300, planned_steps=250) == pytest.approx(0.7)
    with pytest.raises(LwbcError, match="planned_steps"):
        M.compute_motion_quality_over_clip(0.7, steps=10, planned_steps=0)


def test_joint_group_errors_blame_the_right_group() -> None:
    """A wrist offset shows in the wrist error only; a knee offset in the leg error only (27 and 29 columns)."""
    from lwbc.robot.joints import JOINT_NAMES_27, JOINT_NAMES_29

    for names in (JOINT_NAMES_27, JOINT_NAMES_29):
        q_ref = np.zeros((3, len(names)))
        wrist, knee = q_ref.copy(), q_ref.copy()
        wrist[:, names.index("left_wrist_yaw_joint")] = 0.6
        knee[:, names.index("right_knee_joint")] = 0.6
        assert M.compute_joint_group_error_rad(wrist, q_ref, "wrist") == pytest.approx(0.6 / 6)
        assert M.compute_joint_group_error_rad(wrist, q_ref, "arm") == 0.0
        assert M.compute_joint_group_error_rad(wrist, q_ref, "leg") == 0.0
        assert M.compute_joint_group_error_rad(knee, q_ref, "leg") == pytest.approx(0.6 / 12)
        assert M.compute_joint_group_error_rad(knee, q_ref, "wrist") == 0.0
    assert len(M.joint_group_columns("arm", 27)) == 8
    with pytest.raises(LwbcError, match="valid: leg, arm, wrist"):
        M.compute_joint_group_error_rad(q_ref, q_ref, "hands")
    with pytest.raises(LwbcError, match="27 or 29"):
        M.compute_joint_group_error_rad(np.zeros((3, 4)), np.zeros((3, 4)), "leg")


def test_velocity_and_acceleration_error() -> None:
    """A keypoint moving at 1 m/s against a static reference: 1 m/s velocity error, no acceleration error."""
    t = np.arange(10) * 0.02
    ref = np.zeros((10, 1, 3))
    moving = ref.copy()
    moving[:, 0, 0] = t
    assert M.compute_velocity_error(moving, ref, 0.02) == pytest.approx(1.0)
    assert M.compute_acceleration_error(moving, ref, 0.02) == pytest.approx(0.0, abs=1e-9)


def test_jerk_of_a_cubic() -> None:
    """x = t^3 has a constant third derivative of 6 m/s^3."""
    t = np.arange(20) * 0.02
    keypoint = np.zeros((20, 1, 3))
    keypoint[:, 0, 0] = t**3
    assert M.compute_jerk(keypoint, 0.02) == pytest.approx(6.0, rel=1e-6)


def test_foot_sliding_counts_only_loaded_feet() -> None:
    """A swinging foot moving fast is not sliding; the loaded foot's 0.1 m/s is."""
    vel = np.zeros((4, 2, 3))
    vel[:, 0, 0] = 0.1   # left foot loaded, sliding
    vel[:, 1, 1] = 3.0   # right foot in the air
    force = np.stack([np.full(4, 300.0), np.zeros(4)], axis=1)
    assert M.compute_foot_sliding(vel, force) == pytest.approx(0.1)
    assert M.compute_foot_sliding(vel, np.zeros((4, 2))) == 0.0


def test_success_and_stability() -> None:
    """Stability needs both no termination and at least 1,000 steps."""
    assert M.compute_success(False) == 1.0 and M.compute_success(True) == 0.0
    assert M.compute_stability(False, 1000) == 1.0
    assert M.compute_stability(False, 999) == 0.0
    assert M.compute_stability(True, 2000) == 0.0


def test_mismatched_shapes_raise() -> None:
    """A reference of another length is a bug in the caller: one clear error."""
    with pytest.raises(LwbcError, match="same shape|share one shape"):
        M.compute_keypoint_error_mm(_keypoints(5), _keypoints(6))
