"""The README's standing claim: the home pose holds by PD alone at 30 Hz legs, not at 10 Hz."""

from __future__ import annotations

import numpy as np
import pytest

from lwbc.sim.batch import BatchedSim, make_sim_cfg


def _time_to_fall(leg_hz: float, seconds: float = 5.0) -> float | None:
    sim = BatchedSim(make_sim_cfg(1, leg_natural_freq_hz=leg_hz))
    try:
        for k in range(int(seconds / sim.dt_s)):
            sim.step(sim.home_joint_pos[None])
            tilt_deg = np.degrees(np.arccos(np.clip(-sim.projected_gravity_b[0, 2], -1.0, 1.0)))
            if sim.base_pos_w[0, 2] < 0.35 or tilt_deg > 60.0:
                return (k + 1) * sim.dt_s
        return None
    finally:
        sim.close()


@pytest.mark.parametrize(("leg_hz", "stands"), [(30.0, True), (10.0, False)])
def test_home_pose_by_pd_alone(leg_hz: float, stands: bool) -> None:
    """30 Hz legs stand 5 s holding the home pose; at the tracker preset's 10 Hz the robot pitches
    over within 2 s, so a 10 Hz policy must balance actively from its first step."""
    fell = _time_to_fall(leg_hz)
    assert (fell is None) == stands
    if not stands:
        assert fell < 2.0
