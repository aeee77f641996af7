"""Kernels of the tracker preset: each is 1 for perfect tracking and punishes the behaviour it targets."""

from __future__ import annotations

import numpy as np
import pytest

from lwbc.math import yaw_rotmat
from lwbc.tasks import tracker_rewards as T
from lwbc.tasks.reference import reference_foot_contact


def _yaw(deg: float, n: int = 1) -> np.ndarray:
    return yaw_rotmat(np.full(n, np.deg2rad(deg)))


def test_anchor_orientation_fails_a_robot_that_does_not_turn() -> None:
    """Standing still (yaw 0) while the reference has turned 90 degrees scores ~0, tracking scores 1."""
    assert T.compute_anchor_ori(_yaw(0), _yaw(0))[0] == 1.0
    assert T.compute_anchor_ori(_yaw(0), _yaw(90))[0] < 1e-5
    assert T.compute_anchor_ori(_yaw(85), _yaw(90))[0] > 0.9


def test_anchor_position_fails_a_robot_left_behind() -> None:
    """Half a metre behind the reference pelvis scores below 0.1 (sigma 0.3 m)."""
    here, there = np.zeros((1, 3)), np.array([[0.5, 0.0, 0.0]])
    assert T.compute_anchor_pos(here, here)[0] == 1.0
    assert T.compute_anchor_pos(here, there)[0] < 0.1


def test_body_positions_are_anchor_relative_and_heading_aligned() -> None:
    """Moving and turning the whole body together keeps body_pos at 1; a wrong pose lowers it."""
    rng = np.random.default_rng(0)
    keypoint_pos = rng.normal(size=(1, 7, 3))
    anchor = np.array([[0.1, 0.2, 0.8]])
    rot = _yaw(30)
    rel = T.heading_frame_positions(keypoint_pos, anchor, rot)
    moved_keypoint_pos = (np.einsum("nij,nkj->nki", _yaw(120), keypoint_pos - anchor[:, None, :] * [1, 1, 0])
                          + [2.0, -1.0, 0.0])
    moved_keypoint_pos[..., 2] = keypoint_pos[..., 2]
    moved_anchor = np.array([[2.0, -1.0, 0.8]]) + np.einsum("nij,nj->ni", _yaw(120), anchor * [0, 0, 0])
    moved_rel = T.heading_frame_positions(moved_keypoint_pos, moved_anchor, _yaw(150))
    assert np.allclose(rel, moved_rel)
    assert T.compute_body_pos(rel, moved_rel)[0] > 1 - 1e-12
    wrong = rel.copy()
    wrong[:, 3] += [0.0, 0.0, 0.5]  # a hand half a metre too high
    assert T.compute_body_pos(rel, wrong)[0] < 0.97


def test_contact_match_counts_feet_whose_state_agrees() -> None:
    """Both feet agree: 1; one: 0.5; a robot that keeps both feet down while the reference steps: 0.5."""
    assert T.compute_contact_match(np.array([[1, 1]]), np.array([[1, 1]]))[0] == 1.0
    assert T.compute_contact_match(np.array([[1, 1]]), np.array([[1, 0]]))[0] == 0.5
    assert T.compute_contact_match(np.array([[0, 1]]), np.array([[1, 0]]))[0] == 0.0


def test_loaded_foot_speed_ignores_swing_feet_and_grows_linearly() -> None:
    """Only loaded feet count, and twice the slide costs twice as much (a shuffle is not cheap)."""
    vel = np.array([[[0.2, 0.0, 0.0], [3.0, 0.0, 0.0]]])
    force = np.array([[300.0, 0.0]])
    assert np.isclose(T.compute_loaded_foot_speed(force, vel, 100.0)[0], 0.2)
    assert np.isclose(T.compute_loaded_foot_speed(force, 2 * vel, 100.0)[0], 0.4)


def test_residual_magnitude_counts_raw_units_so_a_drifting_wrist_costs_most() -> None:
    """Zero residual (PD target = reference) costs nothing; 12 units on one wrist cost 144, as much
    as 12 units anywhere: the pull back does not shrink with a joint's action scale."""
    zero = np.zeros((2, 27))
    assert np.all(T.compute_residual_magnitude(zero) == 0.0)
    wrist, knee = zero.copy(), zero.copy()
    wrist[0, 19], knee[0, 3] = 12.0, 12.0
    assert T.compute_residual_magnitude(wrist)[0] == pytest.approx(144.0)
    assert T.compute_residual_magnitude(knee)[0] == T.compute_residual_magnitude(wrist)[0]
    assert T.compute_residual_magnitude(wrist)[1] == 0.0


def test_residual_rate_does_not_penalise_the_reference_motion() -> None:
    """A constant residual on a moving reference costs nothing; a jumping residual does."""
    assert T.compute_residual_rate(np.full((1, 27), 0.3), np.full((1, 27), 0.3))[0] == 0.0
    assert T.compute_residual_rate(np.full((1, 27), 0.3), np.zeros((1, 27)))[0] > 2.0


def test_relative_tilt_is_free_for_a_tracked_bow_and_costs_when_not_bowing() -> None:
    """A bow that matches its reference's tilt costs 0; standing upright through it does not."""
    bow = np.array([[0.5, 0.0, -np.sqrt(0.75)]])
    upright = np.array([[0.0, 0.0, -1.0]])
    assert T.compute_relative_tilt(bow, bow)[0] == 0.0
    assert T.compute_relative_tilt(upright, bow)[0] > 0.2


def test_soft_joint_limit_is_zero_inside_and_grows_outside() -> None:
    """Inside 95 % of the range: 0; past it: the distance."""
    lo, hi = np.array([-1.0]), np.array([1.0])
    assert T.compute_soft_joint_limit(np.array([[0.9]]), lo, hi)[0] == 0.0
    assert np.isclose(T.compute_soft_joint_limit(np.array([[1.05]]), lo, hi)[0], 0.1)


def test_reference_foot_contact_marks_stance_and_swing() -> None:
    """A foot resting on the floor is planted; lifted 10 cm or moving fast it is not."""
    fps = 50.0
    t = np.arange(100) / fps
    foot = np.zeros((100, 2, 3))
    swing = (t > 0.5) & (t < 1.0)
    foot[swing, 0, 2] = 0.1 * np.sin(np.pi * (t[swing] - 0.5) / 0.5)
    foot[:, 1, 0] = np.where(t > 1.2, 2.0 * (t - 1.2), 0.0)  # the right foot slides away at 2 m/s
    contact = reference_foot_contact(foot, fps)
    assert contact[:20, 0].all() and not contact[35:45, 0].any()
    assert contact[:50, 1].all() and not contact[70:, 1].any()
