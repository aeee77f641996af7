"""The G1 model: structure, mass, actuation, standing, mirror map, external MJCF validation."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from lwbc.errors import LwbcError
from lwbc.robot.g1 import build_g1_model, build_g1_spec, joint_armature, make_g1_cfg, pd_gains
from lwbc.robot.g1_table import MOTORS, TOTAL_MASS_KG
from lwbc.cli.info import run_info
from lwbc.robot.info import load_external_mjcf, model_summary
from lwbc.robot.joints import (
    JOINT_NAMES_27, JOINT_NAMES_29, KEYPOINT_NAMES, joint_mirror_map, mirror_name, name_mirror_perm,
)


@pytest.fixture(scope="module")
def model27() -> mujoco.MjModel:
    return build_g1_model(make_g1_cfg(27))


def test_27_dof_model_has_the_papers_actuated_joints_in_order(model27: mujoco.MjModel) -> None:
    """The paper's 27 actuated joints (waist roll/pitch locked) must come in the canonical order."""
    names = [model27.joint(model27.actuator_trnid[i, 0]).name for i in range(model27.nu)]
    assert names == list(JOINT_NAMES_27)
    assert len(names) == 27 and model27.nv == 33 and model27.nq == 34
    assert "waist_roll_joint" not in names and "waist_pitch_joint" not in names


def test_29_dof_option_keeps_all_joints() -> None:
    """The full 29-DoF G1 stays available."""
    model = build_g1_model(make_g1_cfg(29))
    assert [model.joint(model.actuator_trnid[i, 0]).name for i in range(model.nu)] == list(JOINT_NAMES_29)


def test_locked_links_are_fused_into_28_links(model27: mujoco.MjModel) -> None:
    """The 28 link masses of the privileged observation are exactly the 27-DoF model's bodies."""
    assert model27.nbody - 1 == 28


def test_total_mass_matches_the_facts_within_one_percent(model27: mujoco.MjModel) -> None:
    """Inertials are copied faithfully: the total mass is the G1's 33.34 kg."""
    assert abs(float(np.sum(model27.body_mass)) - TOTAL_MASS_KG) / TOTAL_MASS_KG < 0.01


def test_armature_is_reflected_inertia_times_parallel_motors(model27: mujoco.MjModel) -> None:
    """Ankles are driven by two 5020 motors, so their armature is twice the reflected inertia."""
    ankle = model27.joint("left_ankle_pitch_joint")
    assert model27.dof_armature[ankle.dofadr[0]] == pytest.approx(2 * MOTORS["5020"].reflected_inertia)
    knee = model27.joint("left_knee_joint")
    assert model27.dof_armature[knee.dofadr[0]] == pytest.approx(MOTORS["7520_22"].reflected_inertia)


def test_reflected_inertia_follows_from_rotor_inertias_and_gears() -> None:
    """The tabled reflected inertia is consistent with the rotor stages: I0 (g1 g2)^2 + I1 g2^2 + I2."""
    for motor in MOTORS.values():
        i0, i1, i2 = motor.rotor_inertias
        _, g1, g2 = motor.gears
        assert i0 * (g1 * g2) ** 2 + i1 * g2**2 + i2 == pytest.approx(motor.reflected_inertia, rel=1e-6)


def test_pd_gains_use_the_reflected_inertia_rule(model27: mujoco.MjModel) -> None:
    """kp = armature * (2 pi f)^2 and the actuator force is clipped at the effort limit."""
    cfg = make_g1_cfg(27)
    kp, kd = pd_gains("left_shoulder_pitch_joint", cfg)
    omega = 2 * np.pi * cfg.pd_natural_freq_hz
    assert kp == pytest.approx(joint_armature("left_shoulder_pitch_joint") * omega**2)
    assert kd == pytest.approx(2 * cfg.pd_damping_ratio * joint_armature("left_shoulder_pitch_joint") * omega)
    act = model27.actuator("left_knee")
    assert act.gainprm[0] == pytest.approx(pd_gains("left_knee_joint", cfg)[0])
    assert tuple(act.forcerange) == (-139.0, 139.0)


def test_physics_200hz_control_50hz() -> None:
    """The paper's rates: 200 Hz physics, 4 substeps per 50 Hz control step."""
    cfg = make_g1_cfg(27)
    model = build_g1_model(cfg)
    assert model.opt.timestep == pytest.approx(0.005) and cfg.substeps == 4


def test_stands_for_5s_with_pd_targets_held_at_home(model27: mujoco.MjModel) -> None:
    """The PD loop alone keeps the robot upright at the home pose on flat ground."""
    data = mujoco.MjData(model27)
    mujoco.mj_resetDataKeyframe(model27, data, model27.key("home").id)
    min_height = np.inf
    for _ in range(1000):
        mujoco.mj_step(model27, data)
        min_height = min(min_height, data.qpos[2])
    assert min_height > 0.6


def test_home_feet_touch_the_floor_without_penetration(model27: mujoco.MjModel) -> None:
    """The home keyframe starts in contact, neither floating nor sunk."""
    data = mujoco.MjData(model27)
    mujoco.mj_resetDataKeyframe(model27, data, model27.key("home").id)
    mujoco.mj_forward(model27, data)
    depths = [c.dist for c in data.contact[: data.ncon]]
    assert data.ncon >= 8 and min(depths) > -0.005


def test_keypoint_sites_exist(model27: mujoco.MjModel) -> None:
    """Each of the 7 tracked keypoints has a site the observations and retargeting use."""
    for name in KEYPOINT_NAMES:
        model27.site(f"kp_{name}")


def test_joint_mirror_map_is_an_involution_and_maps_home_to_itself(model27: mujoco.MjModel) -> None:
    """Mirroring twice is the identity and the symmetric home pose is its own mirror."""
    perm, sign = joint_mirror_map(JOINT_NAMES_27)
    q = np.random.default_rng(0).normal(size=27)
    once = sign * q[perm]
    assert np.allclose(sign * once[perm], q)
    home = model27.key("home").qpos[7:]
    assert np.allclose(sign * home[perm], home)
    assert mirror_name("left_knee_joint") == "right_knee_joint" and mirror_name("waist_yaw_joint") == "waist_yaw_joint"


def test_mirror_map_flips_roll_and_yaw_keeps_pitch() -> None:
    """Reflection through the sagittal plane negates hinges about x and z only."""
    perm, sign = joint_mirror_map(JOINT_NAMES_27)
    idx = JOINT_NAMES_27.index
    assert sign[idx("left_hip_roll_joint")] == -1 and sign[idx("left_hip_pitch_joint")] == 1
    assert sign[idx("waist_yaw_joint")] == -1
    assert perm[idx("left_elbow_joint")] == idx("right_elbow_joint")


def test_mirrored_joint_ranges_are_consistent() -> None:
    """Left and right joint ranges agree under the mirror map (so mirrored motions stay feasible)."""
    model = build_g1_model(make_g1_cfg(29))
    perm, sign = joint_mirror_map(JOINT_NAMES_29)
    lo = np.array([model.joint(n).range[0] for n in JOINT_NAMES_29])
    hi = np.array([model.joint(n).range[1] for n in JOINT_NAMES_29])
    mirrored_lo = np.where(sign > 0, lo[perm], -hi[perm])
    assert np.allclose(mirrored_lo, lo, atol=1e-4)


def test_body_mirror_perm_swaps_sides() -> None:
    """Body and keypoint lists mirror by swapping left and right names."""
    perm = name_mirror_perm(KEYPOINT_NAMES)
    assert [KEYPOINT_NAMES[i] for i in perm][:3] == ["torso", "right_elbow", "left_elbow"]


def test_mirrored_model_is_geometrically_symmetric(model27: mujoco.MjModel) -> None:
    """At a mirrored pose, every keypoint lands on the mirror image of its counterpart."""
    rng = np.random.default_rng(1)
    perm, sign = joint_mirror_map(JOINT_NAMES_27)
    data = mujoco.MjData(model27)
    q = model27.key("home").qpos.copy()
    q[7:] += rng.normal(scale=0.2, size=27)
    data.qpos[:] = q
    mujoco.mj_kinematics(model27, data)
    keypoint = np.array([data.site(f"kp_{n}").xpos.copy() for n in KEYPOINT_NAMES])
    q_m = q.copy()
    q_m[7:] = sign * q[7:][perm]
    data.qpos[:] = q_m
    mujoco.mj_kinematics(model27, data)
    keypoint_m = np.array([data.site(f"kp_{n}").xpos.copy() for n in KEYPOINT_NAMES])
    kperm = name_mirror_perm(KEYPOINT_NAMES)
    assert np.allclose(keypoint_m, keypoint[kperm] * np.array([1, -1, 1]), atol=2e-3)


def test_external_mjcf_with_a_missing_joint_lists_it(tmp_path) -> None:
    """An external model without one of the G1 joints fails with a message naming it."""
    spec = build_g1_spec(make_g1_cfg(27))
    for act in list(spec.actuators):
        if act.target == "left_elbow_joint":
            spec.delete(act)
    spec.delete(spec.joint("left_elbow_joint"))
    spec.delete(spec.key("home"))
    path = tmp_path / "g1_missing.xml"
    path.write_text(spec.to_xml())
    with pytest.raises(LwbcError, match="missing joints: left_elbow_joint"):
        load_external_mjcf(path, make_g1_cfg(27))


def test_external_mjcf_with_the_standard_names_loads(tmp_path) -> None:
    """A G1 MJCF written elsewhere (here: our own, exported) loads when its joints match."""
    path = tmp_path / "g1.xml"
    path.write_text(build_g1_spec(make_g1_cfg(29)).to_xml())
    model = load_external_mjcf(path, make_g1_cfg(29))
    assert model.nu == 29


def test_info_json_has_the_documented_keys(model27: mujoco.MjModel, capsys) -> None:
    """`lwbc info --json` prints one JSON object with the keys scripts rely on."""
    import json

    assert run_info(27, as_json=True) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    for key in ("num_actuated", "actuated_joints", "total_mass_kg", "control_hz", "physics_hz"):
        assert key in out
    assert out["num_actuated"] == 27 and out["physics_hz"] == 200 and out["control_hz"] == 50
    assert model_summary(model27, make_g1_cfg(27))["num_bodies"] == 28


def test_invalid_cfg_lists_valid_values() -> None:
    """A wrong DoF count or rate gives one clear message."""
    with pytest.raises(LwbcError, match="27 or 29"):
        make_g1_cfg(28)
    with pytest.raises(LwbcError, match="whole multiple"):
        make_g1_cfg(27, physics_hz=210.0)
