"""The batched simulator: stepping, determinism, resets, failure recovery, standing."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from lwbc.errors import LwbcError
from lwbc.sim.batch import BatchedSim, make_sim_cfg
from lwbc.sim.randomization import make_randomization_cfg


def _home(sim: BatchedSim) -> np.ndarray:
    return np.tile(sim.home_joint_pos, (sim.num_envs, 1))


def _rollout(seed: int, threads: int, steps: int = 25) -> np.ndarray:
    """Base and joint trajectory of 4 randomised worlds under slightly varying targets."""
    with BatchedSim(make_sim_cfg(4, seed=seed, threads=threads, randomization=make_randomization_cfg())) as sim:
        rng = np.random.default_rng(0)
        out = []
        for _ in range(steps):
            sim.step(_home(sim) + 0.05 * rng.standard_normal((4, sim.num_actions)))
            out.append(sim.state.copy())
        return np.stack(out)


def test_same_seed_gives_identical_trajectories_for_any_thread_count() -> None:
    """Reproducibility: a seed fixes randomisation and physics, whichever thread runs a world."""
    a = _rollout(seed=7, threads=2)
    assert np.array_equal(a, _rollout(seed=7, threads=2))
    assert np.array_equal(a, _rollout(seed=7, threads=1))


def test_different_seeds_give_different_trajectories() -> None:
    """The seed actually drives the randomisation."""
    assert not np.allclose(_rollout(seed=7, threads=1, steps=5), _rollout(seed=8, threads=1, steps=5))


def test_one_control_step_equals_four_plain_mujoco_steps() -> None:
    """The batched step is mj_step x4 with targets held; torques and sensors match MuJoCo's own."""
    with BatchedSim(make_sim_cfg(2, seed=0, threads=1)) as sim:
        targets = _home(sim) + 0.1
        m = sim.models[1]
        d = mujoco.MjData(m)
        mujoco.mj_setState(m, d, sim.state[1], mujoco.mjtState.mjSTATE_FULLPHYSICS)
        sim.step(targets)
        d.ctrl[:] = targets[1]
        for _ in range(4):
            mujoco.mj_step(m, d)
        assert sim.substeps == 4 and sim.dt_s == pytest.approx(0.02)
        assert np.allclose(sim.qpos[1], d.qpos, atol=1e-10) and np.allclose(sim.qvel[1], d.qvel, atol=1e-8)
        assert np.allclose(sim.actuator_torque[1], d.actuator_force, atol=1e-8)
        assert np.allclose(sim.sensordata[1], d.sensordata, atol=1e-8)
        assert np.isclose(sim.time_s[1], 0.02)



def test_sensor_base_pos_is_the_pelvis_of_the_sensor_instant() -> None:
    """Root-relative keypoints need the pelvis of the same instant as the keypoint sensors (3 of 4 substeps)."""
    with BatchedSim(make_sim_cfg(2, seed=0, threads=1)) as sim:
        np.testing.assert_array_equal(sim.sensor_base_pos_w, sim.base_pos_w)  # after a reset: one instant
        sim.qvel[:, 0] = 1.0  # walking pace: 5 ms of travel separates the two instants by 5 mm
        targets = _home(sim) + 0.1
        m = sim.models[0]
        d = mujoco.MjData(m)
        mujoco.mj_setState(m, d, sim.state[0], mujoco.mjtState.mjSTATE_FULLPHYSICS)
        sim.step(targets)
        d.ctrl[:] = targets[0]
        for _ in range(3):
            mujoco.mj_step(m, d)
        assert np.allclose(sim.sensor_base_pos_w[0], d.qpos[:3], atol=1e-10)
        assert np.linalg.norm(sim.base_pos_w[0] - sim.sensor_base_pos_w[0]) > 2e-3
        mujoco.mj_forward(m, d)
        torso = d.site("kp_torso").xpos
        rel_b = d.xmat[m.body("pelvis").id].reshape(3, 3).T @ (torso - d.qpos[:3])
        assert np.allclose(sim.keypoint_pos_b[0, 0], rel_b, atol=1e-8)

def test_reset_of_a_subset_leaves_the_other_worlds_untouched() -> None:
    """Resetting worlds 1 and 3 must not disturb 0 and 2 (state, wrench, clocks)."""
    with BatchedSim(make_sim_cfg(4, seed=1, threads=2, randomization=make_randomization_cfg())) as sim:
        for _ in range(10):
            sim.step(_home(sim))
        before = sim.state.copy()
        torque = sim.base_torque_w.copy()
        sim.reset([1, 3])
        assert np.array_equal(sim.state[[0, 2]], before[[0, 2]])
        assert np.array_equal(sim.base_torque_w[[0, 2]], torque[[0, 2]])
        assert np.all(sim.time_s[[1, 3]] == 0.0) and not np.allclose(sim.state[[1, 3]], before[[1, 3]])


def test_reset_to_a_given_state_uses_it_exactly() -> None:
    """Reference-state initialisation: qpos/qvel given for some worlds are taken as they are."""
    with BatchedSim(make_sim_cfg(3, seed=0, threads=1)) as sim:
        qpos = sim.home_qpos.copy()
        qpos[:2] = [0.5, -0.2]
        qpos[7:] += 0.05
        qvel = np.zeros(sim.base_model.nv)
        qvel[0] = 0.3
        sim.reset([2], qpos=qpos[None], qvel=qvel[None])
        assert np.allclose(sim.qpos[2], qpos) and np.allclose(sim.qvel[2], qvel)
        assert np.allclose(sim.base_lin_vel_w[2], [0.3, 0.0, 0.0])
        with pytest.raises(LwbcError, match="qpos must be"):
            sim.reset([0, 1], qpos=qpos[None])


def test_home_reset_places_the_soles_on_the_ground() -> None:
    """Scaled home poses change the leg length; the pelvis is lowered until the soles touch."""
    cfg = make_randomization_cfg(disable=("reset_base_velocity", "reset_base_torque"))
    with BatchedSim(make_sim_cfg(6, seed=2, threads=1, randomization=cfg)) as sim:
        m, d = sim.models[0], mujoco.MjData(sim.models[0])
        for w in range(6):
            d.qpos[:] = sim.qpos[w]
            mujoco.mj_kinematics(m, d)
            feet = sim.params.foot_geom_ids
            lowest = d.geom_xpos[feet, 2] - np.abs(d.geom_xmat[feet, 8]) * m.geom_size[feet, 1] - m.geom_size[feet, 0]
            assert lowest.min() == pytest.approx(0.0, abs=1e-9)


def test_nan_in_one_world_resets_that_world_only() -> None:
    """A corrupted world is reset to home and counted; its neighbours keep running."""
    with BatchedSim(make_sim_cfg(4, seed=0, threads=2)) as sim:
        for _ in range(3):
            sim.step(_home(sim))
        sim.qpos[2, 9] = np.nan
        others = [0, 1, 3]
        t_before = sim.time_s.copy()
        info = sim.step(_home(sim))
        assert info.failed.tolist() == [False, False, True, False]
        assert sim.failures.tolist() == [0, 0, 1, 0] and info.failures_total == 1
        assert np.isfinite(sim.state).all()
        assert np.allclose(sim.time_s[others], t_before[others] + 0.02)
        assert sim.time_s[2] == pytest.approx(0.02)  # restarted from home, then stepped


def test_mujoco_instability_warning_is_detected_per_world(tmp_path, monkeypatch) -> None:
    """A finite but absurd velocity trips MuJoCo's divergence check; that world alone is reset."""
    monkeypatch.chdir(tmp_path)  # MuJoCo writes its warning log to the working directory
    with BatchedSim(make_sim_cfg(3, seed=0, threads=1)) as sim:
        sim.step(_home(sim))
        sim.qvel[1, 0] = 1e12
        info = sim.step(_home(sim))
        assert info.failed.tolist() == [False, True, False]
        assert abs(sim.qvel[1, 0]) < 10.0 and sim.failures_total == 1
        assert np.allclose(sim.qpos[1, 2], sim.qpos[0, 2], atol=0.02)  # back at home height


def test_bad_targets_are_one_clear_error() -> None:
    """Wrong target shapes or NaN actions name the expected shape / the worlds."""
    with BatchedSim(make_sim_cfg(2, seed=0, threads=1)) as sim:
        with pytest.raises(LwbcError, match=r"\(2, 27\)"):
            sim.step(np.zeros((2, 29)))
        bad = _home(sim)
        bad[1, 0] = np.nan
        with pytest.raises(LwbcError, match=r"worlds \[1\]"):
            sim.step(bad)
        with pytest.raises(LwbcError, match="world ids"):
            sim.reset([5])


def test_bad_sim_settings_are_one_clear_error() -> None:
    """num_envs, threads and seed are validated with the valid range."""
    with pytest.raises(LwbcError, match="num_envs"):
        make_sim_cfg(0)
    with pytest.raises(LwbcError, match="threads"):
        make_sim_cfg(2, threads=-1)


def test_g1_stands_five_seconds_at_home_targets() -> None:
    """Holding the home PD targets without randomisation the G1 stands (pelvis > 0.6 m) for 5 s."""
    with BatchedSim(make_sim_cfg(4, seed=0, threads=2)) as sim:
        lowest = np.inf
        for _ in range(int(5.0 / sim.dt_s)):
            sim.step(_home(sim))
            lowest = min(lowest, float(sim.base_pos_w[:, 2].min()))
        assert lowest > 0.6 and sim.failures_total == 0
        weight = sim.models[0].body_mass.sum() * 9.81
        assert sim.foot_contact_force.sum(axis=1) == pytest.approx(np.full(4, weight), rel=0.05)
        assert np.allclose(sim.foot_lin_vel_w, 0.0, atol=0.01)


def test_saved_state_resumes_exactly() -> None:
    """Exact resume: restoring get_state() on a fresh simulator continues bit for bit."""
    cfg = make_sim_cfg(3, seed=4, threads=2, randomization=make_randomization_cfg(push_interval_s=(0.3, 0.5)))
    with BatchedSim(cfg) as a, BatchedSim(cfg) as b:
        for _ in range(10):
            a.step(_home(a))
        arrays, meta = a.get_state()
        for _ in range(2):
            b.step(_home(b) + 0.1)  # diverge first, so the restore has something to undo
        b.set_state(arrays, meta)
        for _ in range(30):
            ia, ib = a.step(_home(a)), b.step(_home(b))
            assert np.array_equal(ia.pushed, ib.pushed)
        assert np.array_equal(a.state, b.state) and np.array_equal(a.teacher_state(), b.teacher_state())
        a.reset([1])
        b.reset([1])
        assert np.array_equal(a.state, b.state)  # the reset streams were restored too
