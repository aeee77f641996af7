"""The success rule and the episode metrics added for truthful tracking, on hand-built trajectories."""

import math

import numpy as np
import pytest

from lwbc.errors import LwbcError
from lwbc.eval import metrics as M


def _yaw_quat(yaw_rad: np.ndarray) -> np.ndarray:
    yaw = np.asarray(yaw_rad, np.float64)
    return np.stack([np.cos(yaw / 2), np.zeros_like(yaw), np.zeros_like(yaw), np.sin(yaw / 2)], axis=-1)


def _tilt_quat(angle_deg: float) -> np.ndarray:
    a = math.radians(angle_deg)
    return np.array([math.cos(a / 2), math.sin(a / 2), 0.0, 0.0])  # about x


def _rotate_z(points: np.ndarray, yaw_rad: float) -> np.ndarray:
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    out = points.copy()
    out[..., 0], out[..., 1] = c * points[..., 0] - s * points[..., 1], s * points[..., 0] + c * points[..., 1]
    return out


# -- the rule ----------------------------------------------------------------------------------------
def test_yaw_error_wraps_around() -> None:
    """179 deg against -179 deg is 2 deg apart, not 358 (a turn past 180 must not look like a failure)."""
    err = M.yaw_error_deg(_yaw_quat(np.radians([179.0, 10.0])), _yaw_quat(np.radians([-179.0, -80.0])))
    assert err == pytest.approx([2.0, 90.0])


def test_fall_is_low_pelvis_or_tilt_past_sixty_degrees() -> None:
    """A pelvis at 0.34 m or a 61 deg tilt is a fall; 0.36 m upright or 59 deg is not."""
    pos = np.array([[0, 0, 0.34], [0, 0, 0.36], [0, 0, 0.7], [0, 0, 0.7]])
    quat = np.stack([_tilt_quat(0), _tilt_quat(0), _tilt_quat(61), _tilt_quat(59)])
    assert M.is_fallen(pos, quat).tolist() == [True, False, True, False]


def test_judge_step_thresholds_and_priority() -> None:
    """Each breach gives its reason just past its threshold; several at once give the highest priority."""
    fallen = np.array([False, False, False, False, True, False])
    keypoint_err = np.array([0.49, 0.51, 0.1, 0.1, 0.9, 0.9])
    yaw = np.array([44.0, 0.0, 46.0, 44.9, 90.0, 90.0])
    sim = np.array([False, False, False, False, False, True])
    reasons = M.judge_step(fallen, keypoint_err, yaw, sim)
    assert reasons.tolist() == ["", "lost tracking", "heading lost", "", "fall", "simulator failure"]
    both = M.judge_step(np.zeros(1, bool), np.array([0.6]), np.array([50.0]), np.zeros(1, bool))
    assert both.tolist() == ["lost tracking"]


def test_without_reference_only_falls_and_failures_count() -> None:
    """A text-command episode has no reference to lose: huge errors are not a failure, a fall is."""
    reasons = M.judge_step(np.array([False, True]), np.array([5.0, 5.0]), np.array([170.0, 0.0]),
                           np.zeros(2, bool), with_reference=False)
    assert reasons.tolist() == ["", "fall"]


def test_first_failure_reports_reason_and_time() -> None:
    """The first breach wins and its time is the end of that control step."""
    assert M.first_failure(np.array(["", "", "heading lost", "fall"], dtype=object), 0.02) == \
        ("heading lost", pytest.approx(0.06))
    reason, when = M.first_failure(np.array(["", ""], dtype=object), 0.02)
    assert reason == "" and math.isnan(when)


# -- tracking errors ---------------------------------------------------------------------------------
def test_keypoint_error_max_and_subsets() -> None:
    """Max takes the worst frame's mean; hands and feet see only their own keypoints."""
    ref = np.zeros((4, 7, 3))
    keypoint = ref.copy()
    keypoint[2, 3, 0] = 0.7  # left hand off by 0.7 m in one frame
    assert M.compute_keypoint_error_mm(keypoint, ref, reduce="max") == pytest.approx(100.0)
    assert M.compute_keypoint_error_mm(keypoint, ref) == pytest.approx(25.0)
    assert M.compute_keypoint_error_mm(keypoint, ref, M.HAND_KEYPOINTS) == pytest.approx(87.5)
    assert M.compute_keypoint_error_mm(keypoint, ref, M.FOOT_KEYPOINTS) == 0.0
    with pytest.raises(LwbcError, match="reduce"):
        M.compute_keypoint_error_mm(keypoint, ref, reduce="median")


def test_local_keypoint_error_ignores_heading_and_position_but_not_pose() -> None:
    """A body turned 90 deg and moved away has the same local pose; bending one keypoint does not."""
    rng = np.random.default_rng(1)
    ref = rng.normal(size=(5, 7, 3))
    root_ref = rng.normal(size=(5, 3))
    quat_ref = _yaw_quat(np.zeros(5))
    turn = math.pi / 2
    shift = np.array([2.0, -1.0, 0.0])
    keypoint = _rotate_z(ref - root_ref[:, None], turn) + root_ref[:, None] + shift
    root, quat = root_ref + shift, _yaw_quat(np.full(5, turn))
    local = M.compute_local_keypoint_error_mm(keypoint, ref, root, root_ref, quat, quat_ref)
    assert local == pytest.approx(0.0, abs=1e-9)
    assert M.compute_root_relative_keypoint_error_mm(keypoint, ref, root, root_ref) > 100  # not yaw-aligned
    bent = keypoint.copy()
    bent[:, 4, 2] += 0.07
    assert M.compute_local_keypoint_error_mm(bent, ref, root, root_ref, quat, quat_ref) == pytest.approx(10.0)


def test_root_position_error_is_horizontal() -> None:
    """(3, 4) m sideways is 5 m; a height difference is not position drift."""
    ref = np.zeros((3, 3))
    root = np.array([[0, 0, 0.3], [3, 4, 0], [0, 1, 0]], float)
    assert M.compute_root_position_error_m(root, ref) == pytest.approx(2.0)
    assert M.compute_root_position_error_m(root, ref, reduce="max") == pytest.approx(5.0)


def test_root_yaw_error_mean_and_max_wrap() -> None:
    """Headings 350 deg vs 10 deg are 20 deg apart; the mean over (20, 0, 40) is 20, the max 40."""
    quat = _yaw_quat(np.radians([350.0, 0.0, 40.0]))
    ref = _yaw_quat(np.radians([10.0, 0.0, 0.0]))
    assert M.compute_root_yaw_error_deg(quat, ref) == pytest.approx(20.0)
    assert M.compute_root_yaw_error_deg(quat, ref, reduce="max") == pytest.approx(40.0)


def test_root_velocity_error() -> None:
    """A pelvis standing still against a reference walking at 0.5 m/s: 0.5 m/s error."""
    t = np.arange(10) * 0.02
    ref = np.stack([0.5 * t, np.zeros(10), np.full(10, 0.7)], axis=1)
    still = np.tile(ref[0], (10, 1))
    assert M.compute_root_velocity_error(still, ref, 0.02) == pytest.approx(0.5)
    assert M.compute_root_velocity_error(ref + 3.0, ref, 0.02) == pytest.approx(0.0, abs=1e-9)


def test_paper_motion_quality_keeps_the_paper_kernels() -> None:
    """The paper's kernels: 1 m on one keypoint and 2 rad on one joint give 0.5 e^-1/2 + 0.5 e^-1."""
    keypoint, q = np.zeros((3, 7, 3)), np.zeros((3, 27))
    keypoint_err, q_err = keypoint.copy(), q.copy()
    keypoint_err[:, 0, 0], q_err[:, 0] = 1.0, 2.0
    expected = 0.5 * math.exp(-0.5) + 0.5 * math.exp(-1)
    assert M.compute_motion_quality(keypoint_err, keypoint, q_err, q) == pytest.approx(expected)


# -- foot behaviour ----------------------------------------------------------------------------------
def test_reference_contacts_need_low_and_still_feet() -> None:
    """A foot low but moving fast (swing near the ground) is not in contact; low and still is."""
    feet = np.zeros((4, 2, 3))
    feet[:, 1, 0] = np.arange(4) * 0.02  # right foot sliding at 1 m/s along the floor
    feet[2:, 0, 2] = 0.05  # left foot lifted for the last two frames
    c = M.compute_reference_contacts(feet, 0.02)
    assert c[:, 0].tolist() == [True, True, False, False]
    assert not c[:, 1].any()


def test_robot_contacts_from_force() -> None:
    """Above 50 N a foot is in contact."""
    assert M.compute_robot_contacts(np.array([[49.0, 51.0]])).tolist() == [[False, True]]


def test_single_support_share_and_agreement() -> None:
    """Exactly one foot down counts as single support; agreement needs both feet to match."""
    c = np.array([[1, 1], [1, 0], [0, 1], [0, 0]], bool)
    ref = np.array([[1, 1], [1, 0], [1, 0], [1, 1]], bool)
    assert M.compute_single_support_share(c) == pytest.approx(0.5)
    assert M.compute_contact_agreement(c, ref) == pytest.approx(0.5)
    assert M.compute_contact_agreement(ref, ref) == 1.0


def test_touchdowns_per_foot_per_second_with_debounce() -> None:
    """Two real steps of one foot in 1 s (2 feet): 1 touchdown per foot per second; a 1-step flicker is none."""
    left = np.array([1] * 10 + [0] * 10 + [1] * 10 + [0] * 10 + [1] * 10, bool)
    right = np.ones(50, bool)
    right[20] = False  # one-frame flicker of the force
    c = np.stack([left, right], axis=1)
    assert M.compute_touchdowns_per_s(c, 0.02) == pytest.approx(2 / (2 * 1.0))
    with pytest.raises(LwbcError, match="left/right"):
        M.compute_touchdowns_per_s(np.ones((5, 3), bool), 0.02)


def test_loaded_foot_slide_threshold() -> None:
    """A foot carrying 90 N is not loaded (100 N threshold), so its speed is not slide."""
    vel = np.zeros((2, 2, 3))
    vel[:, 0, 0] = 0.2
    assert M.compute_foot_sliding(vel, np.full((2, 2), 90.0)) == 0.0
    assert M.compute_foot_sliding(vel, np.full((2, 2), 200.0)) == pytest.approx(0.1)


def test_travel_ratio_tells_walking_from_standing_and_from_walking_backwards() -> None:
    """1 m forward reference: walking it is 1, standing 0, walking back -1; a reference that stays put has none."""
    from lwbc.eval.metrics import compute_travel_ratio

    t = np.linspace(0.0, 1.0, 51)[:, None]
    ref = np.concatenate([t, 0 * t, 0.8 + 0 * t], axis=1)
    assert compute_travel_ratio(ref, ref) == pytest.approx(1.0)
    assert compute_travel_ratio(np.repeat(ref[:1], 51, axis=0), ref) == pytest.approx(0.0)
    assert compute_travel_ratio(ref * [-1, 1, 1], ref) == pytest.approx(-1.0)
    sideways = ref[:, [1, 0, 2]]
    assert compute_travel_ratio(sideways, ref) == pytest.approx(0.0)  # as far, the wrong way: no progress
    assert np.isnan(compute_travel_ratio(ref, ref * [0.4, 1, 1]))  # 0.4 m reference: below the 0.5 m floor


def test_final_yaw_error_is_where_the_turn_ended() -> None:
    """A 90 deg left turn never made ends 90 deg off; made, 0; overshot to 120 deg, 30."""
    from lwbc.eval.metrics import compute_final_yaw_error_deg

    def yaw_quats(deg: np.ndarray) -> np.ndarray:
        half = np.deg2rad(deg) / 2
        return np.stack([np.cos(half), 0 * half, 0 * half, np.sin(half)], axis=1)

    ref = yaw_quats(np.linspace(0, 90, 20))
    assert compute_final_yaw_error_deg(yaw_quats(np.zeros(20)), ref) == pytest.approx(90.0)
    assert compute_final_yaw_error_deg(ref, ref) == pytest.approx(0.0, abs=1e-9)
    assert compute_final_yaw_error_deg(yaw_quats(np.linspace(0, 120, 20)), ref) == pytest.approx(30.0)
