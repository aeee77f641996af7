"""Metric kernels of the paper experiments on synthetic trajectories (no simulation)."""

import math

import numpy as np
import pytest

from lwbc.errors import LwbcError
from lwbc.eval.drive import action_rate_per_step, jerk_per_step, to_heading_frame
from lwbc.eval.generalization import motion_descriptor, parse_command_table, retrieve
from lwbc.eval.interpolation import blend_embeddings, travel_direction_deg
from lwbc.eval.latent import knn_correct, mirror_reflection, per_sample_silhouette, reflect
from lwbc.eval.stability import stability_values
from lwbc.eval.transitions import switch_statistics

DT = 0.02


def _yaw_quat(yaw: float, t: int) -> np.ndarray:
    return np.tile([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)], (t, 1))


def test_jerk_is_zero_for_constant_acceleration_and_positive_for_a_jolt() -> None:
    """Smoothness must not punish steady acceleration, only its changes."""
    t = np.arange(50) * DT
    smooth = np.stack([0.5 * t**2, 0 * t, 0 * t], axis=1)
    assert np.allclose(jerk_per_step(smooth, DT)[3:], 0.0, atol=1e-6)
    jolt = smooth.copy()
    jolt[25:, 1] += 0.01
    assert np.nanmax(jerk_per_step(jolt, DT)) > 100.0 and np.isnan(jerk_per_step(jolt, DT)[:3]).all()


def test_action_rate_is_step_norm_over_dt() -> None:
    """Action rate is ||a_t - a_(t-1)|| / dt in rad/s."""
    a = np.zeros((3, 2))
    a[1] = [0.03, 0.04]
    assert np.allclose(action_rate_per_step(a, DT)[1:], [0.05 / DT, 0.05 / DT])


def test_travel_direction_is_relative_to_the_start_heading() -> None:
    """A robot facing +y that walks along +y walks 'forward' (0 deg); leftwards is +90 deg."""
    path = np.stack([np.zeros(10), np.linspace(0, 1, 10), np.zeros(10)], axis=1)
    assert travel_direction_deg(path, math.pi / 2) == pytest.approx(0.0, abs=1e-9)
    assert travel_direction_deg(path, 0.0) == pytest.approx(90.0)
    assert np.allclose(to_heading_frame(np.array([1.0, 0.0]), math.pi / 2), [0.0, -1.0])


def test_embedding_blend_endpoints_are_the_commands() -> None:
    """alpha 0 and 1 reproduce the two commands exactly; 0.5 is their midpoint."""
    a, b = np.ones((3, 4)), np.zeros((3, 4))
    out = blend_embeddings(a, b, np.array([0.0, 0.5, 1.0]))
    assert np.allclose(out[:, 0], [1.0, 0.5, 0.0])


def test_descriptor_retrieves_the_motion_type_regardless_of_phase() -> None:
    """A gait started half a cycle later still matches its clip, not a standing one."""
    t = np.arange(200) * DT
    q_walk = np.stack([np.sin(2 * np.pi * t)] * 27, axis=1) * 0.5
    root = np.stack([0.8 * t, 0 * t, 0.75 + 0 * t], axis=1)
    quat = _yaw_quat(0.0, len(t))
    walk = motion_descriptor(q_walk, root, quat, DT)
    stand = motion_descriptor(np.zeros_like(q_walk), np.tile([0, 0, 0.75], (len(t), 1)), quat, DT)
    late = motion_descriptor(np.roll(q_walk, 25, axis=0), root + [0.0, 0.3, 0.0], quat, DT)
    assert retrieve(late, np.stack([stand, walk])) == 1
    assert walk[0] == pytest.approx(0.8)


def test_command_table_rows_and_errors() -> None:
    """Rows split at the first two commas; a bad category names the file, line and choices."""
    rows = parse_command_table("# c\nsimilar, walk_forward, walk, then stop\n\ndifferent,jump_in_place,jump\n", "t.csv")
    assert rows == (("similar", "walk_forward", "walk, then stop"), ("different", "jump_in_place", "jump"))
    with pytest.raises(LwbcError, match=r"t\.csv:2: unknown category 'near'.*similar"):
        parse_command_table("similar, a, b\nnear, a, b\n", "t.csv")
    with pytest.raises(LwbcError, match=r"t\.csv:1: expected 'category, expected_clip, text'"):
        parse_command_table("similar, walk\n", "t.csv")


def test_silhouette_and_knn_see_separated_categories() -> None:
    """Two well-separated clusters: silhouette near 1 and k-NN perfect across held-out episodes."""
    rng = np.random.default_rng(0)
    mu = np.concatenate([rng.normal(0, 0.1, (40, 3)), rng.normal(5, 0.1, (40, 3))])
    labels = np.array(["a"] * 40 + ["b"] * 40)
    groups = np.repeat(np.arange(8), 10)
    assert per_sample_silhouette(mu, labels).mean() > 0.9
    assert knn_correct(mu, labels, groups, 5).mean() == 1.0
    mixed = rng.normal(0, 1, (80, 3))
    assert per_sample_silhouette(mixed, labels).mean() < 0.2


def test_mirror_reflection_maps_symmetric_pairs_onto_each_other() -> None:
    """Centroids symmetric about a plane reflect exactly onto their mirrors; asymmetric ones do not."""
    c = np.array([[1.0, 2.0, 0.0], [-1.0, 2.0, 0.0], [3.0, -1.0, 1.0], [-3.0, -1.0, 1.0], [0.0, 0.0, 5.0]])
    u, origin = mirror_reflection(c, [(0, 1), (3, 2)])
    assert np.allclose(reflect(c[1], u, origin), c[0]) and np.allclose(reflect(c[2], u, origin), c[3])
    skew = c.copy()
    skew[1] = [-1.0, -2.0, 3.0]
    u, origin = mirror_reflection(skew, [(0, 1), (2, 3)])
    assert np.linalg.norm(reflect(skew[1], u, origin) - skew[0]) > 1.0


def test_switch_statistics_separate_the_jolt_from_steady_state() -> None:
    """A spike at the switch raises the switch peak, not the steady mean."""
    t = np.arange(200) * DT
    x = np.ones(200)
    x[100] = 10.0
    peak, steady = switch_statistics(x, t, [t[100]], 0.5)
    assert peak == 10.0 and steady == 1.0
    assert math.isnan(switch_statistics(x, t, [], 0.5)[0])


def test_stability_counts_any_fall_as_failure() -> None:
    """No fall = success; a fall even in the last step fails both metrics."""
    ok = stability_values(np.zeros(1000, bool), 1000)
    late = np.zeros(1000, bool)
    late[-1] = True
    assert ok == {"stability": 1.0, "success": 1.0}
    assert stability_values(late, 1000) == {"stability": 0.0, "success": 0.0}
