"""The balance stage of the built-in library and the kernels it shares: ZMP reference, offline
preview control, the point-mass ZMP, the swing profiles and the cheap pelvis move."""

from __future__ import annotations

import numpy as np
import pytest

from lwbc.motion import builtin
from lwbc.motion.balance import body_zmp, plan_com, point_masses, zmp_reference
from lwbc.motion.gait import Foothold
from lwbc.motion.procedural import (
    GRAVITY_MPS2, assemble_joints, move_pelvis, plateau_step, quintic_hermite, smootherstep,
)

DT = 0.01


def lipm_zmp(x: np.ndarray, omega2: np.ndarray) -> np.ndarray:
    acc = np.gradient(np.gradient(x, DT, axis=0), DT, axis=0)
    return x - acc / omega2[:, None]


def test_preview_plan_tracks_a_weight_shift_and_starts_and_ends_at_rest() -> None:
    """A ZMP stepping 0.1 m sideways and back must be followed by the cart-table model to within
    a millimetre away from the ends, with the plan at rest at both ends (the centre of mass moves
    before the ZMP does: the pendulum must be set falling the right way first)."""
    t = np.arange(0.0, 6.0 + 1e-9, DT)
    ref = np.zeros((t.size, 2))
    ref[:, 1] = 0.1 * (smootherstep((t - 2.0) / 0.4) - smootherstep((t - 4.0) / 0.4))
    omega2 = np.full(t.size, GRAVITY_MPS2 / 0.9)
    x = plan_com(DT, ref, omega2, np.zeros(t.size, dtype=bool))
    inner = (t > 0.5) & (t < 5.5)
    assert np.abs(lipm_zmp(x, omega2) - ref)[inner].max() < 1e-3
    assert np.allclose(x[:3], 0.0, atol=1e-6) and np.allclose(x[-3:], 0.0, atol=1e-6)
    assert x[np.searchsorted(t, 1.9), 1] > 1e-3  # anticipation


def test_preview_plan_flies_ballistically() -> None:
    """In flight no horizontal force acts: the planned centre of mass keeps its velocity."""
    t = np.arange(0.0, 4.0 + 1e-9, DT)
    ref = np.zeros((t.size, 2))
    ref[:, 0] = np.clip(t - 1.0, 0.0, 2.0) * 0.5
    flight = (t > 2.0) & (t < 2.2)
    ref[flight] = np.nan
    x = plan_com(DT, ref, np.full(t.size, 14.0), flight)
    acc = np.diff(x[:, 0], 2) / DT**2
    assert np.abs(acc[flight[1:-1]][2:-2]).max() < 0.05


def test_zmp_reference_walks_along_the_stance_foot_and_rests_between_the_feet() -> None:
    """Standing: midway between the feet; single support: on the stance foot, heel to toe;
    flight (both feet up): NaN. Plan: left up 1.0-1.5, right up 1.2-1.3 and 1.6-1.8."""
    left = [Foothold(np.array([0.0, 0.1]), 0.0, -np.inf, 1.0), Foothold(np.array([0.3, 0.1]), 0.0, 1.5, np.inf)]
    right = [Foothold(np.array([0.0, -0.1]), 0.0, -np.inf, 1.2), Foothold(np.array([0.3, -0.1]), 0.0, 1.3, 1.6),
             Foothold(np.array([0.3, -0.1]), 0.0, 1.8, np.inf)]
    t = np.arange(0.0, 2.5, DT)
    ref, flight = zmp_reference(t, [left, right])
    at = lambda s: ref[np.searchsorted(t, s)]  # noqa: E731
    assert at(0.0)[1] == pytest.approx(0.0) and at(2.4)[1] == pytest.approx(0.0)
    assert at(1.1)[1] == pytest.approx(-0.1) and at(1.7)[1] == pytest.approx(0.1)
    assert at(1.35)[0] < at(1.45)[0] and 0.3 <= at(1.35)[0] <= at(1.45)[0] <= 0.4  # heel to toe
    assert flight[(t > 1.21) & (t < 1.29)].all() and np.isnan(at(1.25)).all()
    assert flight.sum() == np.sum((t > 1.2) & (t < 1.3))


def test_point_mass_model_weighs_the_g1() -> None:
    """The point masses add up to the G1's 33.3 kg, and at rest the ZMP is below their centre."""
    joints = np.repeat(builtin.builtin_motions()[0].joints_w[:1], 40, axis=0)
    pos, kg = point_masses(joints)
    assert kg.sum() == pytest.approx(33.31, abs=0.05) and pos.shape == (40, kg.size, 3)
    zmp, com, acc_z = body_zmp(joints, 0.02)
    assert np.allclose(zmp, com[:, :2], atol=1e-9) and np.allclose(acc_z, 0.0, atol=1e-9)


def test_swing_profiles_start_and_stop_smoothly() -> None:
    """The plateau ramp goes 0 -> 1 monotonically with zero speed and acceleration at both ends
    and a peak speed of 1 / (1 - ramp); the quintic meets its end conditions."""
    u = np.linspace(0.0, 1.0, 100001)
    s = plateau_step(u, 0.25)
    v, a = np.gradient(s, u), np.gradient(np.gradient(s, u), u)
    assert s[0] == 0.0 and s[-1] == pytest.approx(1.0) and np.all(np.diff(s) >= 0)
    assert v.max() == pytest.approx(1.0 / 0.75, rel=1e-3) and abs(v[0]) < 1e-6 and abs(a[5]) < 1e-2
    t = np.linspace(1.0, 3.0, 200001)
    z = quintic_hermite(t, 1.0, 3.0, (1.0, 2.0, 3.0), (4.0, -5.0, 6.0))
    dz = np.gradient(z, t)
    ddz = np.gradient(dz, t)
    assert (z[0], z[-1]) == pytest.approx((1.0, 4.0)) and (dz[0], dz[-1]) == pytest.approx((2.0, -5.0), abs=1e-3)
    assert (ddz[2], ddz[-3]) == pytest.approx((3.0, 6.0), abs=1e-2)


def test_moving_the_pelvis_matches_a_full_assembly() -> None:
    """The balance loop's cheap update (upper body translated, legs solved again) must give the
    joints a full forward kinematics and IK pass gives."""
    recipe = {r.name: r for r in builtin._RECIPES}["walk_forward"]
    t = np.linspace(0.0, 7.0, 701)
    b, _ = recipe.build(t)
    joints, old = assemble_joints(b), b.pelvis_pos_w.copy()
    b.pelvis_pos_w[:, :2] += np.c_[0.03 * np.sin(t), 0.02 * np.cos(3 * t)]
    assert np.abs(move_pelvis(joints, b, old) - assemble_joints(b)).max() < 1e-12
