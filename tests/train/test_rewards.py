"""Each reward term against small hand-computed inputs."""

from __future__ import annotations

import numpy as np
import pytest

from lwbc.tasks import rewards as r


def test_weights_are_the_papers_15_terms() -> None:
    """All 15 terms are present with the paper's weights."""
    assert len(r.REWARD_WEIGHTS) == 15
    assert r.REWARD_WEIGHTS["termination"] == -200.0 and r.REWARD_WEIGHTS["single_stance"] == 1.5
    assert r.REWARD_WEIGHTS["joint_torque"] == -2e-6 and r.REWARD_WEIGHTS["orientation"] == -10.0


def test_lin_vel_z_is_squared_vertical_speed() -> None:
    """Only the vertical component counts."""
    assert r.compute_lin_vel_z(np.array([[3.0, 4.0, 2.0]])) == pytest.approx([4.0])


def test_ang_vel_xy_ignores_yaw_rate() -> None:
    """Turning (yaw) is free, roll and pitch rates are penalised."""
    assert r.compute_ang_vel_xy(np.array([[1.0, 2.0, 10.0]])) == pytest.approx([5.0])


def test_torque_acc_rate_energy_sums() -> None:
    """Sum-of-squares terms on a 2-joint example."""
    tau = np.array([[1.0, -2.0]])
    vel = np.array([[3.0, 0.5]])
    assert r.compute_joint_torque(tau) == pytest.approx([5.0])
    assert r.compute_joint_acc(np.array([[10.0, 0.0]])) == pytest.approx([100.0])
    assert r.compute_action_rate(np.array([[1.0, 1.0]]), np.array([[0.0, 3.0]])) == pytest.approx([5.0])
    assert r.compute_energy(tau, vel) == pytest.approx([9.0 + 1.0])


def test_termination_and_joint_limit_indicators() -> None:
    """Indicators count failures and the number of joints beyond their limits."""
    assert list(r.compute_termination(np.array([True, False]))) == [1.0, 0.0]
    q = np.array([[0.0, 2.0, -2.0]])
    assert r.compute_joint_limit(q, np.array([-1.0, -1, -1]), np.array([1.0, 1, 1])) == pytest.approx([2.0])


def test_orientation_zero_when_level() -> None:
    """A level base has gravity straight down in its frame."""
    assert r.compute_orientation(np.array([[0.0, 0.0, -1.0], [0.6, 0.0, -0.8]])) == pytest.approx([0.0, 0.36])


def test_feet_slide_only_counts_loaded_feet() -> None:
    """A foot in the air may move; a foot carrying > 100 N may not."""
    force = np.array([[150.0, 50.0]])
    vel = np.array([[[1.0, 1.0, 5.0], [3.0, 0.0, 0.0]]])
    assert r.compute_feet_slide(force, vel) == pytest.approx([2.0])


def test_joint_deviation_selects_joints() -> None:
    """Deviation sums absolute offsets of the selected joints only."""
    q = np.array([[0.5, -0.2, 9.0]])
    assert r.compute_joint_deviation(q, np.zeros(3), np.array([0, 1])) == pytest.approx([0.7])


def test_tracking_kernels_are_one_at_zero_error_and_use_paper_scales() -> None:
    """exp(-e^2/2) for keypoints and exp(-e^2/4) for joints."""
    p = np.zeros((1, 7, 3))
    assert r.compute_keypoint_tracking(p, p) == pytest.approx([1.0])
    p_ref = p.copy()
    p_ref[0, 0, 0] = 1.0
    assert r.compute_keypoint_tracking(p, p_ref) == pytest.approx([np.exp(-0.5)])
    assert r.compute_joint_tracking(np.array([[2.0]]), np.array([[0.0]])) == pytest.approx([np.exp(-1.0)])


def test_stance_timer_grows_only_in_single_stance() -> None:
    """Double support and flight reset the timer."""
    t = np.zeros(3)
    force = np.array([[200.0, 0.0], [200.0, 200.0], [0.0, 0.0]])
    t = r.update_stance_time(t, force, 0.02)
    t = r.update_stance_time(t, force, 0.02)
    assert t == pytest.approx([0.04, 0.0, 0.0])


def test_single_stance_needs_lifted_reference_and_window() -> None:
    """Rewarded only while the reference lifts a foot and t_stance lies in [0.1, 0.5] s."""
    t = np.array([0.2, 0.2, 0.05, 0.7])
    ref_h = np.array([[0.0, 0.1], [0.0, 0.01], [0.0, 0.1], [0.1, 0.0]])
    assert r.compute_single_stance(t, ref_h) == pytest.approx([0.2, 0.0, 0.0, 0.0])
