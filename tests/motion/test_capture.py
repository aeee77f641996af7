"""Captured clips made performable: smoothing, foot frames and contacts, the floor and hip-yaw
terms, the balance planner, and (on the shared CMU clips, skipped when absent) the defects the
plain retargeting had: hip-yaw flips, floating stance feet, a ZMP outside support."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from lwbc.motion.capture import (
    CaptureCfg,
    capture_foot_frames,
    leg_twist,
    settle_drop,
    smooth_capture,
)
from lwbc.motion.capture_balance import (
    nearest_inside,
    plan_correction,
    second_difference,
)
from lwbc.motion.contact import SoleGeometry, contact_targets, yaw_pitch_frames
from lwbc.motion.retarget import G1Retargeter
from lwbc.motion.retarget_problem import make_retarget_cfg
from lwbc.motion.scaling import ORI_TARGETS, POS_TARGETS, foot_frames
from lwbc.motion.skeleton import JOINT_INDEX
from tests.motion.test_retarget import random_qpos, targets_from_robot
from fd_jacobian import numeric_data_jacobian

FPS = 50.0


@pytest.fixture(scope="module")
def retargeter() -> G1Retargeter:
    return G1Retargeter(make_retarget_cfg())


# --- pure pieces ---------------------------------------------------------------------------------

def test_smoothing_removes_a_marker_glitch() -> None:
    """A joint that jumps 8 cm for three frames (a swapped marker) must come back within 5 mm of the
    clean motion; a low-pass alone would smear the glitch over its neighbours."""
    fps = 120.0
    t = np.arange(240) / fps
    clean = np.zeros((240, 22, 3))
    clean[..., 0] = 0.2 * np.sin(2 * np.pi * 1.0 * t)[:, None]
    noisy = clean.copy()
    noisy[100:103, 5, 1] += 0.08
    out = smooth_capture(noisy, fps, CaptureCfg())
    assert np.abs(out - clean).max() < 0.005
    assert np.abs(smooth_capture(noisy, fps, CaptureCfg(median_s=0.001)) - clean).max() > 0.01


def _heel_kick(num: int = 5) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A swinging foot pointing down and back (a running stride's heel kick): ankle, toe, pelvis left."""
    ankle = np.tile([0.0, 0.1, 0.4], (num, 1))
    toe = ankle + np.tile([-0.05, 0.0, -0.12], (num, 1))
    return ankle, toe, np.tile([0.0, 1.0, 0.0], (num, 1))


def test_foot_frame_does_not_turn_round_when_the_foot_points_down_and_back() -> None:
    """A foot pointing down and back keeps its lateral axis along the pelvis's left; a
    heading-pitch frame turns half round there, which is what made hip yaw flip by a quarter turn."""
    ankle, toe, left = _heel_kick()
    knee = ankle + np.array([0.25, 0.0, 0.2])  # shin pointing down and back, the knee bent
    rot = capture_foot_frames(ankle, toe, left, 0.0, knee, ankle, (-0.873, 0.524), 0.05)
    assert np.all(rot[:, :, 1] @ np.array([0.0, 1.0, 0.0]) > 0.9)
    joints = np.zeros((5, 22, 3))
    joints[:, JOINT_INDEX["left_ankle"]], joints[:, JOINT_INDEX["left_foot"]] = ankle, toe
    old = foot_frames(joints, "left", np.tile([1.0, 0.0, 0.0], (5, 1)))
    assert np.all(old[:, :, 1] @ np.array([0.0, 1.0, 0.0]) < 0.0)


def test_foot_pitch_stays_within_the_ankle_range_of_the_target_shin() -> None:
    """A toe pointed 80 degrees below a vertical shin asks more of the G1's ankle (0.524 rad) than
    it has; the target is kept 0.05 rad inside the range."""
    num = 3
    ankle = np.tile([0.0, 0.0, 0.1], (num, 1))
    toe = ankle + np.array([np.cos(1.4), 0.0, -np.sin(1.4)]) * 0.12
    knee = ankle + np.array([0.0, 0.0, 0.3])
    rot = capture_foot_frames(ankle, toe, np.tile([0.0, 1.0, 0.0], (num, 1)), 0.0, knee, ankle, (-0.873, 0.524), 0.05)
    shin = np.array([0.0, 0.0, -1.0])
    pitch = np.arcsin(rot[:, :, 0] @ shin)
    assert np.allclose(pitch, 0.524 - 0.05, atol=1e-9)


def test_toe_and_heel_pivots_keep_the_pivot_point_still() -> None:
    """Around a flat plant, the heel pivot before it turns about the plant's heel point and the toe
    pivot after it about its toe point: those points stay where the plant put them, on the floor."""
    num = 30
    sole = SoleGeometry(np.array([0.04, 0.0, -0.0546]),
                        np.array([[0.132, 0.0, -0.0526], [-0.054, 0.0, -0.0526], [0.05, 0.026, -0.0526]]))
    pitch = np.r_[np.linspace(-0.4, -0.04, 10), np.zeros(10), np.linspace(0.04, 0.5, 10)]
    rot = yaw_pitch_frames(np.full(num, 0.2), pitch)
    keypoint = np.tile([0.3, 0.1, sole.rest_z], (num, 1))
    contact = np.ones(num, dtype=bool)
    flat = np.abs(pitch) < 1e-9
    keypoint_c, rot_c, pivot = contact_targets(keypoint, rot, contact, flat, sole, ramp_frames=1)
    toe = keypoint_c + np.einsum("tij,j->ti", rot_c, sole.toe_f - sole.keypoint_f)
    heel = keypoint_c + np.einsum("tij,j->ti", rot_c, sole.heel_f - sole.keypoint_f)
    assert np.all(pivot[:10] == -1) and np.all(pivot[10:20] == 0) and np.all(pivot[20:] == 1)
    assert np.allclose(heel[:20], heel[10], atol=1e-12) and np.allclose(heel[10, 2], 0.0, atol=1e-12)
    assert np.allclose(toe[10:], toe[10], atol=1e-12) and np.allclose(toe[10, 2], 0.0, atol=1e-12)


def test_leg_twist_follows_the_lateral_axis_not_the_toes() -> None:
    """The hip-yaw prior's reference is the foot's lateral axis against the pelvis's: a foot
    pointing straight down (toes undefined in heading) still gives the toe-out it has."""
    pelvis = np.tile(np.eye(3), (2, 1, 1))
    foot = yaw_pitch_frames(np.array([0.2, 0.2]), np.array([0.0, 1.5]))
    twist = leg_twist(pelvis, foot[:, None], 0.6)
    assert np.allclose(twist, 0.2, atol=1e-9)


def test_settle_drop_brings_feet_in_contact_within_reach(retargeter: G1Retargeter) -> None:
    """A hip higher above a planted foot than the leg reaches must come down until it reaches;
    nothing is dropped for a foot in the air."""
    robot, num = retargeter.skeleton, 40
    pos = np.zeros((num, len(POS_TARGETS), 3))
    pelvis_z = robot.leg_m + 0.05 - robot.hip_b[0, 2] - robot.sole_f[0, 2]
    pos[:, POS_TARGETS.index("pelvis")] = [0.0, 0.0, pelvis_z]
    pos[:, POS_TARGETS.index("left_foot")] = [0.0, robot.hip_b[0, 1], 0.0]
    pos[:, POS_TARGETS.index("right_foot")] = [0.0, robot.hip_b[1, 1], 0.3]
    contact = np.zeros((num, 2), dtype=bool)
    contact[:, 0] = True
    cfg = CaptureCfg()
    drop = settle_drop(pos, np.tile(np.eye(3), (num, 1, 1)), contact, robot, FPS, cfg)
    assert np.allclose(drop, 0.05 + (1 - cfg.reach) * robot.leg_m, atol=1e-6)
    assert np.all(settle_drop(pos, np.tile(np.eye(3), (num, 1, 1)), contact & False, robot, FPS, cfg) == 0.0)


def test_nearest_inside_keeps_inside_points_and_pulls_outside_ones_in() -> None:
    """A ZMP inside the polygon by the margin stays put; one outside lands the margin inside."""
    square = np.array([[0.0, 0.0], [0.2, 0.0], [0.2, 0.1], [0.0, 0.1]])
    assert np.allclose(nearest_inside(square, np.array([0.1, 0.05]), 0.015), [0.1, 0.05])
    assert np.allclose(nearest_inside(square, np.array([0.3, 0.05]), 0.015), [0.185, 0.05])
    assert np.allclose(nearest_inside(square, np.array([0.1, -0.2]), 0.015), [0.1, 0.015])


def test_plan_correction_moves_the_cart_table_zmp_by_the_error() -> None:
    """The correction's cart-table ZMP change d - d''/omega^2 must follow a smooth requested change
    (within 3 mm), and no change requested must give no correction."""
    num, dt = 200, 1.0 / FPS
    t = np.arange(num) * dt
    err = np.stack([0.03 * np.exp(-((t - 2.0) / 0.4) ** 2), -0.02 * np.exp(-((t - 1.5) / 0.5) ** 2)], axis=1)
    omega2 = np.full(num, 9.81 / 0.65)
    flight = np.zeros(num, dtype=bool)
    d = plan_correction(dt, err, omega2, flight)
    change = d - second_difference(d, dt) / omega2[:, None]
    assert np.abs(change - err).max() < 0.003
    assert np.abs(plan_correction(dt, np.zeros((num, 2)), omega2, flight)).max() < 1e-9


def test_floor_and_hip_yaw_rows_have_exact_jacobians() -> None:
    """The floor term (sole points below z = 0) and the hip-yaw prior must be differentiated exactly,
    or LM steps that rely on them are rejected."""
    rt = G1Retargeter(make_retarget_cfg(w_floor=1e4, w_hip_yaw=0.05))
    qpos = random_qpos(rt, 3, seed=3)
    qpos[:, 2] = 0.62  # feet a few centimetres into the floor
    targets = targets_from_robot(rt, random_qpos(rt, 3, seed=4))
    targets = dataclasses.replace(targets, hip_yaw_ref=np.full((3, 2), 0.1))
    kin = rt.kinematics(qpos, jacobians=True)
    f0, err = rt.residuals(kin, targets)
    below = kin.foot_points_w[..., 2] < 0
    assert below.any() and f0.shape[1] == 3 * len(POS_TARGETS) + 3 * len(ORI_TARGETS) + 2 + below[0].size
    jac = rt.data_jacobian(kin, targets, err)
    numeric = numeric_data_jacobian(rt, qpos, targets)
    assert np.max(np.abs(jac - numeric)) < 1e-4 * max(1.0, np.abs(numeric).max())


# --- the real CMU clips ------------------------------------------------------------------------

def _hip_yaw_speed(qpos: np.ndarray, rt: G1Retargeter) -> float:
    return float(np.abs(np.diff(qpos[:, 7 + rt.hip_yaw_joints], axis=0)).max() * rt.cfg.fps)


@pytest.fixture(scope="module")
def cmu_motions(cmu_dir: Path) -> dict:
    from lwbc.motion.bvh import load_bvh_folder

    loaded = load_bvh_folder(cmu_dir, cmu_dir / "manifest.json")
    return {m.name: m for m in loaded.motions}


@pytest.fixture(scope="module")
def retargeted(cmu_motions: dict, retargeter: G1Retargeter) -> dict:
    """Two short clips, each with a defect the plain retargeting had: 09_05 (a run, hip yaw flipped
    at 154 rad/s) and 13_39 (a jump, stance feet floated 17 mm)."""
    from lwbc.motion.build import clip_from_result
    from lwbc.motion.check import FeasibilityChecker

    checker = FeasibilityChecker(27)
    out = {}
    for name in ("09_05", "13_39"):
        result = retargeter.retarget(cmu_motions[name])
        out[name] = (result, checker.check_clip(clip_from_result(cmu_motions[name], result)))
    return out


def test_cmu_run_has_no_hip_yaw_flip(retargeted: dict, retargeter: G1Retargeter) -> None:
    """09_05's hip yaw flipped by a quarter turn either way at toe-off (154 rad/s); no hip yaw of a
    retargeted clip may move faster than a performable clip's joints (8 rad/s)."""
    result, _ = retargeted["09_05"]
    assert _hip_yaw_speed(result.qpos, retargeter) <= 8.0


def test_cmu_stance_feet_are_on_the_floor(retargeted: dict) -> None:
    """13_39's planted feet floated 17 mm; they must be within the check's 3 mm, and found planted
    (a check that finds no stance frame would pass any float)."""
    _, report = retargeted["13_39"]
    assert report["stance_float_max_mm"] <= 3.0
    assert report["planted_share"] > 0.5
    assert report["feasible"], report["failed"]


def test_cmu_07_12_foot_speed_is_the_capture_not_the_retargeting(cmu_motions: dict) -> None:
    """07_12 ("brisk walk") moves its captured ankle faster than 8 m/s for over half a second and
    lifts it above the pelvis: the source, not the retargeting, is broken (any walk of the
    manifest keeps its ankles under 6 m/s), so the clip can only be left out (next test)."""
    def ankle_speed(motion) -> np.ndarray:
        ankles = motion.joints_w[:, [JOINT_INDEX["left_ankle"], JOINT_INDEX["right_ankle"]]]
        return np.linalg.norm(np.diff(ankles, axis=0), axis=-1).max(axis=1) * motion.fps

    brisk = cmu_motions["07_12"]
    assert np.sum(ankle_speed(brisk) > 8.0) / brisk.fps > 0.5
    for name in ("02_01", "05_01", "07_01", "07_04"):
        assert ankle_speed(cmu_motions[name]).max() < 6.0, name


@pytest.fixture(scope="module")
def training_spec(cmu_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> dict:
    """``bvh:DIR`` resolved as training does, for a folder holding 07_04 (a walk) and 07_12, with
    the cache in a fresh folder."""
    import contextlib
    import io
    import os

    from lwbc.cli.output import show_progress
    from lwbc.train.run import resolve_motions

    folder = tmp_path_factory.mktemp("cmu_pair")
    entries = [e for e in json.loads((cmu_dir / "manifest.json").read_text()) if e["cmu_trial"] in ("07_04", "07_12")]
    for e in entries:
        e["file"] = str((cmu_dir / e["file"]).resolve())
    (folder / "manifest.json").write_text(json.dumps(entries))
    old = os.environ.get("LWBC_CACHE")
    os.environ["LWBC_CACHE"] = str(tmp_path_factory.mktemp("cache"))
    stderr = io.StringIO()
    show_progress()  # the stages report through logging; the command line routes it to stderr once per process
    try:
        with contextlib.redirect_stderr(stderr):
            clips, ident = resolve_motions(f"bvh:{folder}")
    finally:
        if old is None:
            os.environ.pop("LWBC_CACHE")
        else:
            os.environ["LWBC_CACHE"] = old
    return {"clips": clips, "id": ident, "stderr": stderr.getvalue()}


def test_training_spec_leaves_out_infeasible_clips_and_says_so(training_spec: dict) -> None:
    """The broken 07_12 must not reach training or evaluation; its line on stderr names it and why."""
    from lwbc.motion.capture import CAPTURE_VERSION

    names = [c.name for c in training_spec["clips"]]
    assert "07_12" not in names and "07_04" in names
    lines = [ln for ln in training_spec["stderr"].splitlines() if "left out infeasible clip 07_12" in ln]
    assert len(lines) == 1 and "zmp inside support" in lines[0]
    assert training_spec["id"].endswith(f"@capture{CAPTURE_VERSION}")


def test_every_clip_the_training_spec_keeps_is_feasible(training_spec: dict) -> None:
    """Checked again from the stored clip (not the header's verdict): 07_04 had its ZMP inside
    support in 3 % of frames and a hip yaw at 12 rad/s; every kept clip must pass every threshold."""
    from lwbc.motion.check import FeasibilityChecker

    checker = FeasibilityChecker(27)
    for clip in training_spec["clips"]:
        report = checker.check_clip(clip)
        assert report["feasible"], (clip.name, report["failed"])
        assert clip.stats["mean_keypoint_err_m"] < 0.03


@pytest.mark.slow
def test_cmu_exaggerated_walk_has_no_hip_yaw_flip(cmu_motions: dict, retargeter: G1Retargeter) -> None:
    """08_07's right hip yaw flipped at 44 rad/s in its first frames."""
    assert _hip_yaw_speed(retargeter.retarget(cmu_motions["08_07"]).qpos, retargeter) <= 8.0


@pytest.mark.slow
def test_cmu_wave_stance_feet_do_not_float(cmu_motions: dict, retargeter: G1Retargeter) -> None:
    """141_16 (a standing wave) had a foot 21 mm above the floor while planted."""
    from lwbc.motion.build import clip_from_result
    from lwbc.motion.check import FeasibilityChecker

    motion = cmu_motions["141_16"]
    report = FeasibilityChecker(27).check_clip(clip_from_result(motion, retargeter.retarget(motion)))
    assert report["stance_float_max_mm"] <= 3.0 and report["planted_share"] > 0.5
