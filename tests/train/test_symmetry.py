"""Physical symmetry: a mirrored initial state, driven by mirrored targets, gives the mirrored motion."""

from __future__ import annotations

import numpy as np

from lwbc.robot.joints import JOINT_NAMES_27, joint_mirror_map, mirror_quat_wxyz
from lwbc.sim.batch import BatchedSim, make_sim_cfg


def test_mirrored_initial_state_simulates_to_the_mirrored_trajectory() -> None:
    """The mirror functions used by the symmetry loss match the robot's actual dynamics."""
    perm, sign = joint_mirror_map(JOINT_NAMES_27)
    sim = BatchedSim(make_sim_cfg(2, seed=0, threads=1))
    rng = np.random.default_rng(0)
    qpos = sim.home_qpos.copy()
    qpos[7:] += rng.normal(scale=0.05, size=27)
    qpos_m = qpos.copy()
    qpos_m[1] *= -1
    qpos_m[3:7] = mirror_quat_wxyz(qpos[3:7])
    qpos_m[7:] = sign * qpos[7:][perm]
    sim.reset([0, 1], qpos=np.stack([qpos, qpos_m]))
    home = sim.home_joint_pos
    for k in range(50):  # one second
        offset = 0.1 * np.sin(0.2 * k)  # an asymmetric, time-varying target pattern
        target = home + offset * np.linspace(-1, 1, 27)
        target_m = sign * target[perm]
        sim.step(np.stack([target, target_m]))
        a, b = sim.qpos[0], sim.qpos[1]
        assert abs(a[1] + b[1]) < 0.01 and abs(a[0] - b[0]) < 0.01
        assert np.allclose(sign * a[7:][perm], b[7:], atol=0.03)
    sim.close()
