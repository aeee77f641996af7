"""Observation builders and the student history: sizes, block contents, frames, sampling."""

from __future__ import annotations

import numpy as np
import pytest

from lwbc.errors import LwbcError
from lwbc.robot.joints import KEYPOINT_NAMES
from lwbc.sim.batch import BatchedSim, make_sim_cfg
from lwbc.sim.layout import PRIVILEGED_LAYOUT, PROPRIO_LAYOUT, TEACHER_STATE_LAYOUT, offsets
from lwbc.math import quat_to_rotmat
from lwbc.sim.observations import build_proprio_obs, projected_gravity, to_base_frame

P, T, V = offsets(PROPRIO_LAYOUT), offsets(TEACHER_STATE_LAYOUT), offsets(PRIVILEGED_LAYOUT)


@pytest.fixture(scope="module")
def sim() -> BatchedSim:
    s = BatchedSim(make_sim_cfg(3, seed=0, threads=1))
    yield s
    s.close()


def test_observation_sizes_match_the_layouts(sim: BatchedSim) -> None:
    """The policies are built for o_t in R^90 and s_t in R^175 (64 privileged)."""
    assert sim.proprio_obs().shape == (3, 90)
    assert sim.teacher_state().shape == (3, 175)
    assert sim.privileged_obs().shape == (3, 64)


def test_standing_at_home_the_blocks_hold_what_they_say(sim: BatchedSim) -> None:
    """Upright at home: gravity (0, 0, -1), joint_pos 0, no velocity, last_action 0."""
    sim.reset(np.arange(3))
    o = sim.proprio_obs()
    assert np.allclose(o[:, P["projected_gravity_b"]], [0.0, 0.0, -1.0])
    assert np.allclose(o[:, P["joint_pos"]], 0.0)
    assert np.allclose(o[:, P["joint_vel"]], 0.0) and np.allclose(o[:, P["base_lin_vel_b"]], 0.0)
    assert np.allclose(o[:, P["last_action"]], 0.0)
    s = sim.teacher_state()
    assert np.allclose(s[:, T["projected_gravity_b"]], [0.0, 0.0, -1.0])
    assert np.allclose(s[:, T["privileged"]], sim.privileged_obs())


def test_keypoints_in_the_base_frame_sit_where_the_robot_has_them(sim: BatchedSim) -> None:
    """At home the torso is above the pelvis, the feet ~0.78 m below, left hand at +y."""
    sim.reset(np.arange(3))
    keypoint_pos_b = sim.teacher_state()[:, T["keypoint_pos_b"]].reshape(3, len(KEYPOINT_NAMES), 3)
    assert np.allclose(keypoint_pos_b, sim.keypoint_pos_b)
    idx = {k: i for i, k in enumerate(KEYPOINT_NAMES)}
    assert np.all(keypoint_pos_b[:, idx["torso"], 2] > 0.0)
    assert np.allclose(keypoint_pos_b[:, idx["left_foot"], 2], -sim.base_pos_w[:, 2], atol=0.01)
    assert np.all(keypoint_pos_b[:, idx["left_hand"], 1] > 0.1)
    assert np.all(keypoint_pos_b[:, idx["right_hand"], 1] < -0.1)


def test_privileged_block_reports_the_world_parameters(sim: BatchedSim) -> None:
    """Armature and link masses are the model's, in joint and body order."""
    priv = sim.privileged_obs()
    assert np.allclose(priv[:, V["joint_armature"]], sim.models[0].dof_armature[6:])
    assert np.allclose(priv[:, V["link_mass"]], sim.models[0].body_mass[1:])


def test_last_action_is_the_last_target_minus_home(sim: BatchedSim) -> None:
    """The student sees its previous command relative to home, as the layout documents."""
    sim.reset(np.arange(3))
    targets = np.tile(sim.home_joint_pos, (3, 1)) + 0.02
    sim.step(targets)
    assert np.allclose(sim.proprio_obs()[:, P["last_action"]], 0.02)
    custom = np.full((3, 27), 0.5)
    assert np.allclose(sim.teacher_state(custom)[:, T["last_action"]], 0.5)


def test_free_joint_convention_base_frames() -> None:
    """Linear qvel is world frame, angular qvel base frame: check both on a yawed robot."""
    with BatchedSim(make_sim_cfg(1, seed=0, threads=1)) as s:
        qpos = s.home_qpos.copy()
        qpos[3:7] = [np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)]  # yaw +90 deg
        qvel = np.zeros(s.base_model.nv)
        qvel[0] = 1.0  # world +x
        qvel[3] = 1.0  # about the base x axis = world +y
        s.reset([0], qpos=qpos[None], qvel=qvel[None])
        assert np.allclose(s.base_lin_vel_b[0], [0.0, -1.0, 0.0])
        assert np.allclose(s.base_ang_vel_w[0], [0.0, 1.0, 0.0])
        assert np.allclose(s.projected_gravity_b[0], [0.0, 0.0, -1.0])


def test_projected_gravity_follows_a_tilt() -> None:
    """Pitched forward by 90 deg, gravity points along the base +x axis."""
    q = np.array([[np.cos(np.pi / 4), 0.0, np.sin(np.pi / 4), 0.0]])
    assert np.allclose(projected_gravity(quat_to_rotmat(q)), [[1.0, 0.0, 0.0]])
    assert np.allclose(to_base_frame(quat_to_rotmat(q), np.array([[0.0, 0.0, -1.0]])), [[1.0, 0.0, 0.0]])


def test_a_block_of_the_wrong_width_is_one_clear_error() -> None:
    """Feeding a 29-joint vector into the 27-joint layout names the block."""
    n = 2
    with pytest.raises(LwbcError, match="joint_pos"):
        build_proprio_obs(np.zeros((n, 29)), np.zeros((n, 27)), np.zeros((n, 3)), np.zeros((n, 3)),
                          np.zeros((n, 3)), np.zeros((n, 27)))
