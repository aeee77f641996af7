"""LM retargeting: Jacobians, the banded solve, recovery of known G1 motion, limits, scaling,
ground handling, and validation on the shared CMU clips (skipped when they are absent)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from lwbc.errors import LwbcError
from lwbc.motion.lm import (
    SmoothedNormalSolver, difference_qpos, integrate_qpos, smoothed_normal_matrix_dense,
    so3_left_jacobian_inv, so3_log, solve_smoothed_normal_equations,
)
from lwbc.motion.retarget import G1Retargeter
from lwbc.motion.retarget_problem import make_retarget_cfg
from lwbc.motion.scaling import (
    ORI_TARGETS, POS_TARGETS, RetargetTargets, ScaleFactors, ground_offsets, make_targets, resample,
)
from lwbc.motion.skeleton import JOINT_INDEX, HumanMotion
from fd_jacobian import numeric_data_jacobian


@pytest.fixture(scope="module")
def retargeter() -> G1Retargeter:
    return G1Retargeter(make_retarget_cfg())


def random_qpos(rt: G1Retargeter, num: int, seed: int, smooth: bool = True) -> np.ndarray:
    """Smooth random G1 trajectories inside the joint limits (a moving, turning base)."""
    rng = np.random.default_rng(seed)
    t = np.arange(num) / 50.0
    qpos = np.tile(rt.home_qpos, (num, 1))
    mid, half = 0.5 * (rt.lower + rt.upper), 0.5 * (rt.upper - rt.lower)
    freq = rng.uniform(0.3, 1.0, rt.lower.size) if smooth else rng.uniform(5, 10, rt.lower.size)
    phase = rng.uniform(0, 2 * np.pi, rt.lower.size)
    amp = 0.35 * half * rng.uniform(0.3, 1.0, rt.lower.size)
    centre = np.clip(rt.home_qpos[7:], mid - 0.5 * half, mid + 0.5 * half)
    qpos[:, 7:] = centre + amp * np.sin(2 * np.pi * freq * t[:, None] + phase)
    qpos[:, 0] = 0.4 * t
    qpos[:, 2] = 0.75 + 0.02 * np.sin(2 * np.pi * t)
    yaw_pitch_roll = np.stack([0.3 * np.sin(t), 0.1 * np.sin(1.3 * t), 0.05 * np.cos(0.7 * t)], axis=1)
    qpos[:, 3:7] = Rotation.from_euler("ZYX", yaw_pitch_roll).as_quat(scalar_first=True)
    return qpos


def targets_from_robot(rt: G1Retargeter, qpos: np.ndarray) -> RetargetTargets:
    """Exact targets of a G1 trajectory (what a perfect human-to-robot map would produce)."""
    kin = rt.kinematics(qpos)
    num = qpos.shape[0]
    return RetargetTargets(
        pos_w=kin.pos_w.copy(), rot_w=kin.rot_w.copy(), ori_gain=np.ones((num, len(ORI_TARGETS))),
        twist_axis_w=kin.rot_w[..., :, 0].copy(), twist_weight=np.ones((num, len(ORI_TARGETS))),
        scale=ScaleFactors(1.0, 1.0, 1.0, 1.0, 1.0), ground_offset_m=np.zeros(num),
        standing=np.zeros((num, 2), dtype=bool), ground_lift_m=np.zeros(num),
    )


def test_data_jacobian_matches_finite_differences(retargeter: G1Retargeter) -> None:
    """The analytic (mj_jacSite + SO(3) log) Jacobian must be the derivative LM steps rely on."""
    rt = retargeter
    qpos = random_qpos(rt, 3, seed=1)
    targets = targets_from_robot(rt, random_qpos(rt, 3, seed=2))
    targets = RetargetTargets(**{**targets.__dict__, "twist_weight": np.full((3, len(ORI_TARGETS)), 0.3)})
    kin = rt.kinematics(qpos, jacobians=True)
    f0, err = rt.residuals(kin, targets)
    jac = rt.data_jacobian(kin, targets, err)
    numeric = numeric_data_jacobian(rt, qpos, targets)
    assert np.max(np.abs(jac - numeric)) < 1e-5 * max(1.0, np.abs(numeric).max())


def test_left_jacobian_inverse_linearises_the_log_map() -> None:
    """log(exp(d) exp(phi)) ~ phi + J_l^-1(phi) d is what makes orientation residuals converge."""
    rng = np.random.default_rng(3)
    phi = rng.normal(size=3)
    phi *= 2.5 / np.linalg.norm(phi)
    d = rng.normal(size=3) * 1e-6
    composed = (Rotation.from_rotvec(d) * Rotation.from_rotvec(phi)).as_rotvec()
    assert np.allclose(composed, phi + so3_left_jacobian_inv(phi) @ d, atol=1e-11)
    assert np.allclose(so3_left_jacobian_inv(np.zeros(3)), np.eye(3))


def test_integrate_and_difference_are_inverse(retargeter: G1Retargeter) -> None:
    """Smoothness residuals (differences) and LM updates (integration) must share one tangent space."""
    qpos = random_qpos(retargeter, 2, seed=4)
    step = np.random.default_rng(5).normal(size=(1, retargeter.nv)) * 0.1
    moved = integrate_qpos(qpos[:1], step)
    assert np.allclose(difference_qpos(np.concatenate([qpos[:1], moved]))[0], step[0], atol=1e-12)


def test_banded_solve_equals_dense_solve() -> None:
    """The banded Cholesky must solve exactly the block-tridiagonal LM system, fixed unknowns included."""
    rng = np.random.default_rng(6)
    num, n, w = 7, 5, 0.4
    a = rng.normal(size=(num, 4, n))
    blocks = np.swapaxes(a, 1, 2) @ a + 0.05 * np.eye(n)
    rhs = rng.normal(size=(num, n))
    dense = smoothed_normal_matrix_dense(blocks, w)
    assert np.allclose(solve_smoothed_normal_equations(blocks, w, rhs).reshape(-1),
                       np.linalg.solve(dense, rhs.reshape(-1)), atol=1e-12)
    fixed = rng.random((num, n)) < 0.25
    free = ~fixed.reshape(-1)
    expected = np.zeros(num * n)
    expected[free] = np.linalg.solve(dense[np.ix_(free, free)], rhs.reshape(-1)[free])
    solver = SmoothedNormalSolver(num, n, w)
    assert np.allclose(solver.solve(blocks, rhs, 0.0, fixed).reshape(-1), expected, atol=1e-12)
    assert np.allclose(solver.solve(blocks, rhs, 0.0, fixed).reshape(-1), expected, atol=1e-12)


def test_banded_solve_with_the_acceleration_term_equals_dense_solve() -> None:
    """With the second-difference term the band doubles (frames two apart couple): the banded
    solve must still equal the dense one, fixed unknowns included."""
    rng = np.random.default_rng(8)
    num, n, w, w2 = 8, 4, 0.3, 0.9
    a = rng.normal(size=(num, 3, n))
    blocks = np.swapaxes(a, 1, 2) @ a + 0.05 * np.eye(n)
    rhs = rng.normal(size=(num, n))
    dense = smoothed_normal_matrix_dense(blocks, w, w2)
    assert np.allclose(solve_smoothed_normal_equations(blocks, w, rhs, w_accel=w2).reshape(-1),
                       np.linalg.solve(dense, rhs.reshape(-1)), atol=1e-12)
    fixed = rng.random((num, n)) < 0.25
    free = ~fixed.reshape(-1)
    expected = np.zeros(num * n)
    expected[free] = np.linalg.solve(dense[np.ix_(free, free)], rhs.reshape(-1)[free])
    assert np.allclose(SmoothedNormalSolver(num, n, w, w2).solve(blocks, rhs, 0.0, fixed).reshape(-1), expected,
                       atol=1e-12)


def test_known_g1_trajectory_is_recovered(retargeter: G1Retargeter) -> None:
    """Targets made by the G1 itself must be matched (keypoints to < 2 mm) from the default start."""
    rt = G1Retargeter(make_retarget_cfg(w_smooth=1e-4, max_iterations=30, rel_tol=1e-6))
    truth = random_qpos(rt, 60, seed=7)
    targets = targets_from_robot(rt, truth)
    qpos, info = rt.solve(targets)
    kin = rt.kinematics(qpos)
    assert np.abs(kin.pos_w - targets.pos_w).max() < 2e-3
    assert np.sqrt(np.mean((qpos[:, 7:] - truth[:, 7:]) ** 2)) < 0.02
    assert info["final_cost"] < 1e-3 * info["initial_cost"]


def test_joint_limits_hold_for_unreachable_targets(retargeter: G1Retargeter) -> None:
    """Targets far outside the workspace must still give configurations inside every joint limit."""
    rt = retargeter
    targets = targets_from_robot(rt, random_qpos(rt, 20, seed=8, smooth=False))
    wild = targets.pos_w + np.random.default_rng(9).normal(size=targets.pos_w.shape) * 0.6
    qpos, _ = rt.solve(RetargetTargets(**{**targets.__dict__, "pos_w": wild}))
    assert np.all(qpos[:, 7:] >= rt.lower) and np.all(qpos[:, 7:] <= rt.upper)
    assert np.all(np.isfinite(qpos))


def synthetic_walk(num: int = 150, fps: float = 60.0, leg_m: float = 0.45) -> HumanMotion:
    """A stick-figure human walking forward at 1 m/s with swinging legs and arms."""
    t = np.arange(num) / fps
    phase = 2 * np.pi * 0.9 * t
    j = np.zeros((num, 22, 3))
    pelvis = np.stack([1.0 * t, np.zeros(num), np.full(num, 2 * leg_m + 0.1)], axis=1)

    def put(name: str, pos: np.ndarray) -> None:
        j[:, JOINT_INDEX[name]] = pos

    put("pelvis", pelvis)
    for side, sign in (("left", 1.0), ("right", -1.0)):
        swing = 0.35 * np.sin(phase) * sign
        hip = pelvis + [0.0, 0.09 * sign, -0.05]
        knee = hip + leg_m * np.stack([np.sin(swing), np.zeros(num), -np.cos(swing)], axis=1)
        bend = swing - 0.3 * np.clip(np.sin(phase * sign + 1.0), 0, None)
        ankle = knee + leg_m * np.stack([np.sin(bend), np.zeros(num), -np.cos(bend)], axis=1)
        put(f"{side}_hip", hip)
        put(f"{side}_knee", knee)
        put(f"{side}_ankle", ankle)
        put(f"{side}_foot", ankle + [0.13, 0.0, -0.06])
        shoulder = pelvis + [0.0, 0.18 * sign, 0.48]
        arm = -0.3 * np.sin(phase) * sign
        elbow = shoulder + 0.28 * np.stack([np.sin(arm), np.zeros(num), -np.cos(arm)], axis=1)
        put(f"{side}_collar", pelvis + [0.0, 0.07 * sign, 0.45])
        put(f"{side}_shoulder", shoulder)
        put(f"{side}_elbow", elbow)
        put(f"{side}_wrist", elbow + 0.25 * np.stack([np.sin(arm + 0.4), np.zeros(num), -np.cos(arm + 0.4)], 1))
    for name, dz in (("spine1", 0.1), ("spine2", 0.22), ("spine3", 0.28), ("neck", 0.5), ("head", 0.6)):
        put(name, pelvis + [0.0, 0.0, dz])
    j[..., 2] -= j[:, [JOINT_INDEX["left_foot"], JOINT_INDEX["right_foot"]], 2].min() - 0.02
    return HumanMotion(name="synthetic_walk", joints_w=j, fps=fps, captions=("a person walks",), difficulty="easy")


def test_synthetic_human_walk_retargets_cleanly(retargeter: G1Retargeter) -> None:
    """A plain human walk must map within the 3 cm target, inside the limits and above the floor."""
    result = retargeter.retarget(synthetic_walk())
    s = result.stats
    assert result.qpos.shape == (int(round(149 / 60 * 50)) + 1, retargeter.nq)
    assert s["mean_keypoint_err_m"] < 0.03
    assert s["joint_limit_violations"] == 0
    assert s["max_penetration_m"] < 1e-9


def test_scaling_maps_segments_to_robot_lengths(retargeter: G1Retargeter) -> None:
    """The bone-scaled targets must have the robot's thigh and forearm lengths whatever the human size."""
    for leg_m in (0.4, 0.5):
        motion = synthetic_walk(leg_m=leg_m)
        targets = make_targets(motion.joints_w, retargeter.skeleton, "walk", motion.fps)
        knee = targets.pos_w[:, POS_TARGETS.index("left_knee")]
        sk = retargeter.skeleton
        assert np.isclose(targets.scale.thigh, sk.thigh_m / leg_m)
        hand = targets.pos_w[:, POS_TARGETS.index("left_hand")]
        elbow = targets.pos_w[:, POS_TARGETS.index("left_elbow")]
        assert np.allclose(np.linalg.norm(hand - elbow, axis=1), sk.forearm_m)
        assert np.all(np.isfinite(knee))


def test_collapsed_skeleton_is_a_clear_error(retargeter: G1Retargeter) -> None:
    """A skeleton whose limbs have no length must fail with a message naming the clip and segment."""
    joints = np.zeros((10, 22, 3))
    joints += np.random.default_rng(10).normal(size=(1, 22, 3)) * 1e-3
    motion = HumanMotion(name="broken", joints_w=joints, fps=50.0, captions=(), difficulty="easy")
    with pytest.raises(LwbcError, match=r"motion 'broken'.*thigh"):
        retargeter.retarget(motion)


def test_ground_offsets_follow_a_drifting_floor_and_keep_flight() -> None:
    """Stance soles must land on z = 0 on a drifting mocap floor, and a jump must keep its height."""
    fps = 50.0
    t = np.arange(200) / fps
    floor = 0.02 * t
    jump = np.where((t > 2.0) & (t < 2.4), 0.25 * np.sin(np.pi * (t - 2.0) / 0.4), 0.0)
    sole = np.stack([floor + jump, floor + jump], axis=1)
    standing = np.repeat((jump == 0)[:, None], 2, axis=1)
    offset, lift = ground_offsets(sole, sole, standing, fps, window_s=1.0, smooth_s=0.0)
    grounded = sole + offset[:, None] + lift
    assert np.all(grounded >= -1e-12)
    assert np.abs(grounded[standing]).max() < 0.025
    assert grounded[(t > 2.15) & (t < 2.25)].min() > 0.2


def test_resample_keeps_duration_and_values() -> None:
    """Resampling to 50 fps must keep the clip's duration and interpolate smooth motion exactly enough."""
    t = np.arange(121) / 120.0
    joints = np.broadcast_to(np.sin(t)[:, None, None], (121, 22, 3)).copy()
    out = resample(joints, 120.0, 50.0, "clip")
    assert out.shape[0] == 51
    assert np.allclose(out[:, 0, 0], np.sin(np.arange(51) / 50.0), atol=1e-6)
    with pytest.raises(LwbcError, match="too short"):
        resample(joints[:2], 120.0, 50.0, "clip")


def test_logmap_handles_identity_and_half_turns() -> None:
    """Orientation residuals must be finite for identical and opposite frames."""
    rots = Rotation.from_rotvec([[0, 0, 0], [np.pi, 0, 0], [0, 0.3, 0]]).as_matrix()
    logs = so3_log(rots)
    assert np.allclose(np.linalg.norm(logs, axis=1), [0, np.pi, 0.3])


# --- validation on real motion capture (the shared CMU clips) ---------------------------------

@pytest.fixture(scope="module")
def manifest(cmu_dir: Path) -> list[dict]:
    """The CMU manifest entries (the ``cmu_dir`` fixture skips when the clips are absent)."""
    return json.loads((cmu_dir / "manifest.json").read_text())


@pytest.fixture(scope="module")
def cmu_results(cmu_dir: Path, retargeter: G1Retargeter) -> dict:
    from lwbc.motion.bvh import load_bvh_folder

    loaded = load_bvh_folder(cmu_dir, cmu_dir / "manifest.json")
    assert not loaded.failures, loaded.failures
    return {m.name: (m, retargeter.retarget(m)) for m in loaded.motions}


@pytest.mark.slow
def test_every_cmu_clip_retargets(cmu_results: dict, manifest: list[dict]) -> None:
    """Every clip of the manifest must retarget inside the limits and above the floor; every clip
    the training library keeps (feasible) follows the scaled human within 3 cm on average."""
    from lwbc.motion.build import clip_from_result
    from lwbc.motion.check import FeasibilityChecker

    checker = FeasibilityChecker(27)
    assert len(cmu_results) == len(manifest)
    for name, (motion, result) in cmu_results.items():
        assert result.stats["joint_limit_violations"] == 0, name
        assert result.stats["max_penetration_m"] < 1e-6, name
        if checker.check_clip(clip_from_result(motion, result))["feasible"]:
            assert result.stats["mean_keypoint_err_m"] < 0.03, name


@pytest.mark.slow
def test_cmu_walks_keep_their_scaled_forward_travel(cmu_results: dict, manifest: list[dict]) -> None:
    """Walking clips must travel as far as the scaled human does (within 15 %)."""
    walks = [e["cmu_trial"] for e in manifest if "walk" in e["cmu_description"]]
    assert walks
    for name in walks:
        motion, result = cmu_results[name]
        hips = 0.5 * (motion.joints_w[:, JOINT_INDEX["left_hip"]] + motion.joints_w[:, JOINT_INDEX["right_hip"]])
        human_m = np.linalg.norm(hips[-1, :2] - hips[0, :2]) * result.targets.scale.root
        robot_m = np.linalg.norm(result.qpos[-1, :2] - result.qpos[0, :2])
        assert abs(robot_m - human_m) <= 0.15 * human_m, (name, robot_m, human_m)


@pytest.mark.slow
def test_cmu_wave_keeps_the_feet_planted(cmu_results: dict, manifest: list[dict],
                                        retargeter: G1Retargeter) -> None:
    """Waving hello must not move the feet: each foot stays within 5 cm and touches the floor."""
    wave = next(e["cmu_trial"] for e in manifest if "wave" in e["cmu_description"].lower())
    _, result = cmu_results[wave]
    feet = result.keypoint_pos_w[:, [5, 6]]
    drift_m = np.linalg.norm(feet[:, :, :2] - feet[:1, :, :2], axis=-1)
    assert drift_m.max() < 0.05
    # The source's right foot rocks on its heel (its toe joint rises 10 cm), so the robot's may
    # lift a few centimetres too; what must hold is support: one foot on the floor at all times.
    lowest_m = retargeter.kinematics(result.qpos, feet=True).foot_points_w[..., 2].min(axis=2)
    assert np.all(lowest_m.min(axis=1) < 0.015)
    assert np.all(lowest_m < 0.05)
    assert result.stats["mean_foot_slide_m_per_s"] < 0.1
