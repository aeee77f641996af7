"""Domain randomisation: every term lands in the paper's range, switches off, scales, pushes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lwbc.errors import LwbcError
from lwbc.sim.batch import BatchedSim, make_sim_cfg
from lwbc.sim.layout import PRIVILEGED_LAYOUT, offsets
from lwbc.sim.randomization import (
    PushScheduler, combined_friction, make_randomization_cfg, randomization_cfg_from_dict,
    restitution_to_damping_ratio,
)

N = 16


@pytest.fixture(scope="module")
def rsim() -> BatchedSim:
    sim = BatchedSim(make_sim_cfg(N, seed=3, threads=1, randomization=make_randomization_cfg()))
    yield sim
    sim.close()


@pytest.fixture(scope="module")
def plain() -> BatchedSim:
    sim = BatchedSim(make_sim_cfg(N, seed=3, threads=1))
    yield sim
    sim.close()


def test_foot_friction_is_the_physx_average_with_the_ground(rsim: BatchedSim) -> None:
    """MuJoCo's one friction coefficient must be (mu_static + 1) / 2, i.e. within [0.6, 0.8]."""
    feet = rsim.params.foot_geom_ids
    mu_s = rsim.params.static_friction
    assert np.all((mu_s >= 0.2) & (mu_s <= 0.6)) and np.ptp(mu_s) > 0
    for w, m in enumerate(rsim.models):
        assert np.allclose(m.geom_friction[feet, 0], (mu_s[w] + 1.0) / 2.0)
    assert np.all((rsim.params.dynamic_friction >= 0.2) & (rsim.params.dynamic_friction <= 0.6))


def test_restitution_sets_the_contact_damping_ratio(rsim: BatchedSim) -> None:
    """Soles get solref (0.02, zeta(e)) with e in [0, 0.4]; other geoms keep MuJoCo's default."""
    feet = rsim.params.foot_geom_ids
    e = rsim.params.restitution
    assert np.all((e >= 0.0) & (e <= 0.4))
    for w, m in enumerate(rsim.models):
        assert np.allclose(m.geom_solref[feet, 0], 0.02)
        assert np.allclose(m.geom_solref[feet, 1], restitution_to_damping_ratio(e[w]))
        assert np.allclose(m.geom_solref[0], rsim.base_model.geom_solref[0])


def test_damping_ratio_reproduces_the_restitution_of_a_damped_bounce() -> None:
    """A spring-damper with zeta bounces back with e = exp(-zeta pi / sqrt(1 - zeta^2))."""
    e = np.array([0.05, 0.2, 0.4, 0.9])
    zeta = restitution_to_damping_ratio(e)
    assert np.allclose(np.exp(-zeta * math.pi / np.sqrt(1 - zeta**2)), e)
    assert restitution_to_damping_ratio(0.0) == 1.0


def test_link_and_base_masses_land_in_range(rsim: BatchedSim) -> None:
    """Links x[0.9, 1.1]; the pelvis additionally +-1 kg; the models carry what is reported."""
    base = rsim.base_model.body_mass[1:]
    mass = rsim.params.link_mass_kg
    ratio = mass[:, 1:] / base[1:]
    assert np.all((ratio >= 0.9) & (ratio <= 1.1)) and np.ptp(ratio) > 0.1
    assert np.all((mass[:, 0] >= 0.9 * base[0] - 1.0) & (mass[:, 0] <= 1.1 * base[0] + 1.0))
    for w, m in enumerate(rsim.models):
        assert np.allclose(m.body_mass[1:], mass[w])
        assert np.isclose(m.body_subtreemass[0], mass[w].sum())  # derived constants refreshed


def test_armature_and_default_joint_offsets_land_in_range(rsim: BatchedSim) -> None:
    """Armature x[0.8, 1.2] of the nominal; calibration offsets within +-0.05 rad."""
    nominal = rsim.base_model.dof_armature[6:]
    ratio = rsim.params.armature / nominal
    assert np.all((ratio >= 0.8) & (ratio <= 1.2)) and np.ptp(ratio) > 0.2
    for w, m in enumerate(rsim.models):
        assert np.allclose(m.dof_armature[6:], rsim.params.armature[w])
    off = rsim.params.joint_offset_rad
    assert np.all(np.abs(off) <= 0.05) and np.ptp(off) > 0.05


def test_calibration_offset_is_added_to_the_applied_targets(rsim: BatchedSim) -> None:
    """The per-world default-position offset shifts what the PD loop tracks, not the command."""
    targets = np.tile(rsim.home_joint_pos, (N, 1))
    rsim.step(targets)
    applied = rsim.rollout_control[:, :, :rsim.num_actions]
    assert np.allclose(applied, (targets + rsim.params.joint_offset_rad)[:, None, :])
    assert np.allclose(rsim.last_targets, targets)


def test_reset_terms_land_in_range(rsim: BatchedSim) -> None:
    """Base velocity +-0.5, joints x[0.5, 1.5] of home (within limits), joint velocity 0, torque +-5."""
    rsim.reset(np.arange(N))
    lin, ang = rsim.base_lin_vel_w, rsim.base_ang_vel_w
    assert np.all(np.abs(lin) <= 0.5) and np.all(np.abs(ang) <= 0.5 + 1e-12) and np.ptp(lin) > 0.3
    home = rsim.home_joint_pos
    nz = np.abs(home) > 1e-6
    scale = rsim.joint_pos[:, nz] / home[nz]
    lo, hi = rsim.joint_lower_rad[nz], rsim.joint_upper_rad[nz]
    inside = (rsim.joint_pos[:, nz] > lo + 1e-9) & (rsim.joint_pos[:, nz] < hi - 1e-9)
    assert np.all((scale[inside] >= 0.5 - 1e-12) & (scale[inside] <= 1.5 + 1e-12)) and np.ptp(scale) > 0.5
    assert np.allclose(rsim.joint_pos[:, ~nz], 0.0)
    assert np.allclose(rsim.joint_vel, 0.0)
    torque = rsim.base_torque_w
    assert np.all(np.abs(torque) <= 5.0) and np.ptp(torque) > 3.0
    pelvis_rows = rsim.num_actions + 6 * rsim._pelvis + np.arange(3, 6)
    assert np.allclose(rsim.rollout_control[:, :, pelvis_rows], torque[:, None, :])


def test_reset_torque_is_reported_in_the_base_frame(rsim: BatchedSim) -> None:
    """The privileged obs carries the held pelvis torque rotated into the base frame."""
    rsim.reset(np.arange(N))
    priv = rsim.privileged_obs()
    sl = offsets(PRIVILEGED_LAYOUT)
    expected = np.einsum("nji,nj->ni", rsim.rot_wb, rsim.base_torque_w)
    assert np.allclose(priv[:, sl["external_torque_b"]], expected)
    assert np.allclose(priv[:, sl["static_friction"]][:, 0], rsim.params.static_friction)
    assert np.allclose(priv[:, sl["link_mass"]], rsim.params.link_mass_kg)


def test_disabled_randomisation_keeps_the_nominal_model(plain: BatchedSim) -> None:
    """With every term off, worlds are the nominal G1 at home, at rest, unpushed."""
    base = plain.base_model
    for m in plain.models:
        assert np.array_equal(m.body_mass, base.body_mass)
        assert np.array_equal(m.geom_friction, base.geom_friction)
        assert np.array_equal(m.dof_armature, base.dof_armature)
    assert np.all(plain.params.joint_offset_rad == 0.0)
    assert np.allclose(plain.joint_pos, plain.home_joint_pos)
    assert np.all(plain.qvel == 0.0) and np.all(plain.base_torque_w == 0.0)
    assert np.isclose(combined_friction(plain.params.static_friction[0], 1.0), base.geom_friction[plain.params.foot_geom_ids[0], 0])
    assert np.all(np.isinf(plain._pushes.time_left_s))


def test_scale_shrinks_every_range_about_its_centre() -> None:
    """scale=0.5 halves each half-width (push interval excepted); scale=0 removes the spread."""
    half = make_randomization_cfg(scale=0.5)
    assert half.static_friction == pytest.approx((0.3, 0.5))
    assert half.link_mass_scale == pytest.approx((0.95, 1.05))
    assert half.reset_base_torque_nm == pytest.approx((-2.5, 2.5))
    assert half.push_interval_s == (10.0, 15.0)
    zero = make_randomization_cfg(scale=0.0)
    assert zero.armature_scale == pytest.approx((1.0, 1.0))


def test_individual_terms_switch_off() -> None:
    """disable=... turns one term off and leaves the others on."""
    cfg = make_randomization_cfg(disable=("push", "armature"))
    assert not cfg.on("push") and not cfg.on("armature") and cfg.on("link_mass")


@pytest.mark.parametrize("kwargs, match", [
    (dict(disable=("wind",)), "valid: reset_base_velocity"),
    (dict(static_friction=(0.6, 0.2)), "low <= high"),
    (dict(scale=-1.0), "scale must be >= 0"),
    (dict(push_interval_s=(0.0, 1.0)), "push_interval_s"),
    (dict(gravity=1.0), "valid: terms"),
])
def test_bad_randomisation_settings_are_one_clear_error(kwargs: dict, match: str) -> None:
    """A typo or an inverted range names the field and what is valid."""
    with pytest.raises(LwbcError, match=match):
        make_randomization_cfg(**kwargs)


def test_push_intervals_are_between_10_and_15_seconds() -> None:
    """The interval scheduler pushes each world every 10-15 s with +-1 m/s in x and y only."""
    sched = PushScheduler(make_randomization_cfg(), 8, np.random.default_rng(0))
    sched.reset(np.arange(8))
    last = np.zeros(8)
    gaps: list[float] = []
    for k in range(1, 3001):  # 60 s at 50 Hz
        due, delta = sched.tick(0.02)
        t = k * 0.02
        gaps += list(t - last[due])
        last[due] = t
        assert np.all(np.abs(delta[:, :2]) <= 1.0) and np.all(delta[:, 2] == 0.0)
    assert len(gaps) >= 8 * 3
    assert min(gaps) >= 10.0 - 0.02 - 1e-9 and max(gaps) <= 15.0 + 0.02 + 1e-9


def test_push_changes_base_velocity_by_the_commanded_amount() -> None:
    """Right after a scheduled push the base velocity differs from an unpushed twin by exactly delta."""
    pushed_cfg = make_randomization_cfg(push_interval_s=(0.1, 0.1))
    quiet_cfg = make_randomization_cfg(disable=("push",))
    a = BatchedSim(make_sim_cfg(4, seed=5, threads=1, randomization=pushed_cfg))
    b = BatchedSim(make_sim_cfg(4, seed=5, threads=1, randomization=quiet_cfg))
    targets = np.tile(a.home_joint_pos, (4, 1))
    for _ in range(4):
        assert not a.step(targets).pushed.any()
        b.step(targets)
        assert np.array_equal(a.state, b.state)  # push draws use their own stream
    info = a.step(targets)
    b.step(targets)
    assert info.pushed.all()
    assert np.allclose(a.base_lin_vel_w - b.base_lin_vel_w, info.push_delta_vel_w, atol=1e-12)
    assert np.all(np.abs(info.push_delta_vel_w[:, :2]) > 0) and np.all(info.push_delta_vel_w[:, 2] == 0)
    assert np.allclose(a.base_ang_vel_b, b.base_ang_vel_b) and np.allclose(a.qpos, b.qpos)
    a.close()
    b.close()


def test_direct_push_adds_the_velocity_in_the_world_frame(plain: BatchedSim) -> None:
    """push() adds delta to the free joint's linear velocity, which MuJoCo keeps in the world frame."""
    plain.reset(np.arange(N))
    before = plain.base_lin_vel_w.copy()
    plain.push([2], np.array([[0.7, -0.4, 0.0]]))
    assert np.allclose(plain.base_lin_vel_w[2] - before[2], [0.7, -0.4, 0.0])
    assert np.allclose(plain.base_lin_vel_w[[0, 1, 3]], before[[0, 1, 3]])


def test_reset_does_not_restart_the_push_schedule() -> None:
    """Resetting every world each second (like short episodes) must not postpone pushes forever."""
    cfg = make_randomization_cfg(push_interval_s=(1.0, 2.0))
    sim = BatchedSim(make_sim_cfg(3, seed=2, threads=1, randomization=cfg))
    targets = np.tile(sim.home_joint_pos, (3, 1))
    before = sim._pushes.time_left_s.copy()
    sim.reset(np.arange(3))
    assert np.array_equal(sim._pushes.time_left_s, before)  # the countdown runs through resets
    last = np.zeros(3)
    for k in range(1, 301):  # 6 s, a reset every 50 steps
        info = sim.step(targets)
        t = k * sim.dt_s
        assert np.all(t - last[~info.pushed] <= 2.0 + 1e-9)  # never 2 s without a push
        last[info.pushed] = t
        if k % 50 == 0:
            sim.reset(np.arange(3))
    assert np.all(sim.push_count >= 3)
    sim.close()


def test_push_count_survives_exact_resume_and_old_states_load() -> None:
    """push_count is part of the saved state; a state saved before it existed loads with it at zero."""
    cfg = make_sim_cfg(2, seed=3, threads=1, randomization=make_randomization_cfg(push_interval_s=(0.1, 0.2)))
    with BatchedSim(cfg) as a, BatchedSim(cfg) as b:
        targets = np.tile(a.home_joint_pos, (2, 1))
        for _ in range(20):
            a.step(targets)
        arrays, meta = a.get_state()
        assert arrays["push_count"].sum() > 0
        b.set_state(arrays, meta)
        assert np.array_equal(a.push_count, b.push_count)
        old = {k: v for k, v in arrays.items() if k != "push_count"}
        b.set_state(old, meta)
        assert np.all(b.push_count == 0)
        ia, ib = a.step(targets), b.step(targets)
        assert np.array_equal(a.state, b.state) and np.array_equal(ia.pushed, ib.pushed)


def test_teleport_sets_the_state_without_reset_draws() -> None:
    """teleport() puts exactly the given state (no base-velocity draw) and recomputes the keypoints."""
    with BatchedSim(make_sim_cfg(2, seed=1, threads=1, randomization=make_randomization_cfg())) as sim:
        qpos, qvel = sim.qpos.copy(), np.zeros((2, sim.qvel.shape[1]))
        qpos[:, 0] += 1.5
        keypoint_before = sim.keypoint_pos_w.copy()
        sim.teleport([0, 1], qpos, qvel)
        assert np.array_equal(sim.qpos, qpos) and np.all(sim.qvel == 0.0)
        assert np.allclose(sim.keypoint_pos_w[..., 0] - keypoint_before[..., 0], 1.5, atol=1e-9)


def test_a_configuration_reads_back_from_its_json_form() -> None:
    """What a checkpoint stores (asdict, terms as a sorted list) gives the same configuration; an
    unknown field is named with the valid ones."""
    import dataclasses
    import json

    cfg = make_randomization_cfg(push_interval_s=(1.0, 3.0), default_joint_pos_offset_rad=(-0.01, 0.01),
                                 disable=("armature",))
    stored = json.loads(json.dumps({**dataclasses.asdict(cfg), "terms": sorted(cfg.terms)}))
    assert randomization_cfg_from_dict(stored) == cfg
    with pytest.raises(LwbcError, match="push_interval_s"):
        randomization_cfg_from_dict({**stored, "push_every_s": 2.0}, "teacher.pt")
