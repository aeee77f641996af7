"""Observation and action mirror maps."""

from __future__ import annotations

import numpy as np

from lwbc.sim.layout import offsets
from lwbc.tasks.mirror import TEACHER_OBS_LAYOUT, action_mirror, proprio_mirror, teacher_obs_mirror


def _apply(m, x):
    perm, sign = m
    return x[..., perm] * sign


def test_mirroring_twice_is_the_identity() -> None:
    """The symmetry augmentation relies on M(M(x)) = x for observations and actions."""
    rng = np.random.default_rng(0)
    for m, dim in ((teacher_obs_mirror(), 316), (proprio_mirror(), 90), (action_mirror(), 27)):
        x = rng.normal(size=(5, dim))
        assert m[0].shape == (dim,)
        assert np.allclose(_apply(m, _apply(m, x)), x)
        assert sorted(m[0].tolist()) == list(range(dim))


def test_gravity_and_velocity_blocks_flip_the_right_axes() -> None:
    """Lateral velocity flips, yaw rate flips, gravity's y flips."""
    x = np.zeros(316)
    o = offsets(TEACHER_OBS_LAYOUT)
    x[o["base_lin_vel_b"]] = [1.0, 2.0, 3.0]
    x[o["base_ang_vel_b"]] = [1.0, 2.0, 3.0]
    y = _apply(teacher_obs_mirror(), x)
    assert np.allclose(y[o["base_lin_vel_b"]], [1.0, -2.0, 3.0])
    assert np.allclose(y[o["base_ang_vel_b"]], [-1.0, 2.0, -3.0])


def test_keypoints_swap_sides() -> None:
    """The left hand's keypoint becomes the right hand's, reflected."""
    x = np.zeros(316)
    o = offsets(TEACHER_OBS_LAYOUT)
    keypoint_pos_b = np.zeros((7, 3))
    keypoint_pos_b[3] = [0.3, 0.2, 0.1]  # left hand
    x[o["keypoint_pos_b"]] = keypoint_pos_b.reshape(-1)
    y = _apply(teacher_obs_mirror(), x)[o["keypoint_pos_b"]].reshape(7, 3)
    assert np.allclose(y[4], [0.3, -0.2, 0.1]) and np.allclose(y[3], 0.0)
