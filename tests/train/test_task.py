"""The tracking task on tiny clips: shapes, rewards, resets, exact resume."""

from __future__ import annotations

import numpy as np

from lwbc.tasks.tracking import TrackingTask, make_task_cfg


def test_observation_is_316_dims_and_reference_matches_at_reset(tiny_clips) -> None:
    """After reference-state initialisation the robot's keypoints sit on the reference."""
    task = TrackingTask(make_task_cfg(num_envs=4, seed=0, randomize=False, threads=1), tiny_clips)
    obs = task.observation()
    assert obs.shape == (4, 316) and obs.dtype == np.float32
    ref = task.ref.frame(task.clip, task.time_s)
    err = np.linalg.norm(task.sim.keypoint_pos_w - ref.keypoint_pos_w, axis=-1)
    assert err.max() < 0.02
    task.close()


def test_zero_residual_tracks_and_logs_every_term(tiny_clips) -> None:
    """With zero residual the PD loop follows the reference well enough to earn tracking reward."""
    task = TrackingTask(make_task_cfg(num_envs=4, seed=1, randomize=False, threads=1), tiny_clips)
    rewards = []
    for _ in range(25):
        res = task.step(np.zeros((4, 27)))
        rewards.append(res.reward)
    assert len([k for k in res.log if k.startswith("Reward/")]) == 15
    assert res.log["Reward/keypoint_tracking"] > 0.8
    assert np.isfinite(np.array(rewards)).all()
    task.close()


def test_terminated_worlds_are_reset(tiny_clips) -> None:
    """A fallen robot terminates and is re-initialised on a reference."""
    task = TrackingTask(make_task_cfg(num_envs=2, seed=2, randomize=False, threads=1), tiny_clips)
    task.sim.qpos[0, 3:7] = [np.cos(0.6), np.sin(0.6), 0.0, 0.0]  # world 0 tilted by 69 degrees
    res = task.step(np.zeros((2, 27)))
    assert res.terminated[0] and res.reward[0] < -1.0
    assert task.episode_time_s[0] == 0.0 and task.episode_time_s[1] > 0.0
    task.close()


def test_without_auto_reset_a_terminated_world_stays_until_an_explicit_reset(tiny_clips) -> None:
    """auto_reset=False (evaluation): the step leaves a finished world as it is; an explicit reset still applies."""
    import dataclasses

    cfg = dataclasses.replace(make_task_cfg(num_envs=2, seed=2, randomize=False, threads=1), auto_reset=False)
    task = TrackingTask(cfg, tiny_clips)
    task.sim.qpos[0, 3:7] = [np.cos(0.6), np.sin(0.6), 0.0, 0.0]  # world 0 tilted by 69 degrees
    res = task.step(np.zeros((2, 27)))
    assert res.terminated[0]
    assert task.episode_time_s[0] > 0.0 and abs(task.sim.qpos[0, 4]) > 0.3  # not re-initialised: still tilted
    task.reset(np.array([0]), clip=np.array([0]), time_s=np.array([0.0]))
    assert task.episode_time_s[0] == 0.0 and abs(task.sim.qpos[0, 4]) < 0.1
    task.close()


def test_get_state_set_state_continues_identically(tiny_clips) -> None:
    """Exact resume: a restored task produces the same future as the original."""
    cfg = make_task_cfg(num_envs=3, seed=3, randomize=True, threads=1)
    a = TrackingTask(cfg, tiny_clips)
    rng = np.random.default_rng(0)
    actions = rng.normal(scale=0.3, size=(40, 3, 27))
    for k in range(10):
        a.step(actions[k])
    arrays, meta = a.get_state()
    b = TrackingTask(cfg, tiny_clips)
    b.set_state(arrays, meta)
    for k in range(10, 40):
        ra, rb = a.step(actions[k]), b.step(actions[k])
        assert np.array_equal(ra.obs, rb.obs) and np.array_equal(ra.reward, rb.reward)
    a.close()
    b.close()
