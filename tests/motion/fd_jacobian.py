"""Central finite differences of the retargeter's residuals, to check its analytic data Jacobian."""

from __future__ import annotations

import numpy as np

from lwbc.motion.lm import integrate_qpos


def numeric_data_jacobian(rt, qpos: np.ndarray, targets, eps: float = 1e-6) -> np.ndarray:
    """(T, R, nv) derivative of ``rt.residuals`` at ``qpos`` along every velocity direction."""
    num_frames = qpos.shape[0]
    columns = []
    for k in range(rt.nv):
        step = np.zeros((num_frames, rt.nv))
        step[:, k] = eps
        f_plus, _ = rt.residuals(rt.kinematics(integrate_qpos(qpos, step)), targets)
        f_minus, _ = rt.residuals(rt.kinematics(integrate_qpos(qpos, -step)), targets)
        columns.append((f_plus - f_minus) / (2 * eps))
    return np.stack(columns, axis=-1)
