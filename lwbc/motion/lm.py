"""Numerical building blocks of the whole-sequence Levenberg-Marquardt retargeting.

SO(3) helpers (rotation-matrix logarithm, inverse left Jacobian), composition and differencing of
free-base configurations in MuJoCo's tangent space (world-frame base translation, a local
rotation-vector increment, joint-angle increments), and the banded solver of the smoothed normal
equations (J^T J + lambda I + w_smooth S^T S) dq = rhs, whose coupling between neighbouring frames
keeps the half-bandwidth at nv so ``scipy.linalg.solveh_banded`` solves it in O(T nv^3).
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import solveh_banded
from scipy.spatial.transform import Rotation

from lwbc.errors import LwbcError


# --- SO(3) and configuration-space helpers ----------------------------------------------------

def so3_log(rot: np.ndarray) -> np.ndarray:
    """Rotation vectors (..., 3) of rotation matrices (..., 3, 3)."""
    flat = rot.reshape(-1, 3, 3)
    return Rotation.from_matrix(flat).as_rotvec().reshape(rot.shape[:-2] + (3,))


def skew(v: np.ndarray) -> np.ndarray:
    """Cross-product matrices (..., 3, 3) of vectors (..., 3)."""
    z = np.zeros(v.shape[:-1])
    return np.stack([np.stack([z, -v[..., 2], v[..., 1]], -1), np.stack([v[..., 2], z, -v[..., 0]], -1),
                     np.stack([-v[..., 1], v[..., 0], z], -1)], -2)


def so3_left_jacobian_inv(phi: np.ndarray) -> np.ndarray:
    """Inverse left Jacobian of SO(3): log(exp(d) exp(phi)) = phi + J_l^-1(phi) d + O(d^2)."""
    theta = np.linalg.norm(phi, axis=-1)[..., None, None]
    small = theta < 1e-4
    t = np.where(small, 1.0, theta)
    coef = np.where(small, 1.0 / 12.0, 1.0 / t**2 - (1.0 + np.cos(t)) / (2.0 * t * np.sin(t)))
    k = skew(phi)
    return np.eye(3) - 0.5 * k + coef * (k @ k)


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    w1, v1, w2, v2 = a[..., :1], a[..., 1:], b[..., :1], b[..., 1:]
    return np.concatenate([w1 * w2 - np.sum(v1 * v2, -1, keepdims=True),
                           w1 * v2 + w2 * v1 + np.cross(v1, v2)], axis=-1)


def _quat_exp(v: np.ndarray) -> np.ndarray:
    theta = np.linalg.norm(v, axis=-1, keepdims=True)
    sinc = np.where(theta < 1e-9, 0.5, np.sin(0.5 * theta) / np.maximum(theta, 1e-12))
    return np.concatenate([np.cos(0.5 * theta), sinc * v], axis=-1)


def _quat_log(q: np.ndarray) -> np.ndarray:
    q = np.where(q[..., :1] < 0, -q, q)
    n = np.linalg.norm(q[..., 1:], axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(n, q[..., :1])
    return np.where(n < 1e-12, 2.0 * q[..., 1:], angle * q[..., 1:] / np.maximum(n, 1e-12))


def integrate_qpos(qpos: np.ndarray, dq: np.ndarray) -> np.ndarray:
    """q (+) dq for (T, nq) configurations and (T, nv) tangent steps (MuJoCo's convention)."""
    out = qpos.copy()
    out[:, :3] += dq[:, :3]
    quat = _quat_mul(qpos[:, 3:7], _quat_exp(dq[:, 3:6]))
    out[:, 3:7] = quat / np.linalg.norm(quat, axis=1, keepdims=True)
    out[:, 7:] += dq[:, 6:]
    return out


def difference_qpos(qpos: np.ndarray) -> np.ndarray:
    """Tangent differences q_{t+1} (-) q_t, shape (T-1, nv)."""
    conj = qpos[:-1, 3:7] * np.array([1.0, -1.0, -1.0, -1.0])
    rel = _quat_mul(conj, qpos[1:, 3:7])
    return np.concatenate([np.diff(qpos[:, :3], axis=0), _quat_log(rel), np.diff(qpos[:, 7:], axis=0)], axis=1)


# --- the banded normal equations ---------------------------------------------------------------

class SmoothedNormalSolver:
    """Solves (blockdiag(blocks) + damping I + w_smooth S^T S) x = rhs for one sequence length.

    ``blocks`` is (T, n, n) symmetric positive semi-definite, ``rhs`` (T, n); S is the
    first-difference matrix [-I I; -I I; ...], so the matrix is banded with half-bandwidth n
    (the coupling blocks are -w I) and a banded Cholesky (LAPACK pbsv) solves it in O(T n^3).
    ``fixed`` (T, n) marks unknowns held at zero (joints pressed against a limit): their rows and
    columns are removed, so the other unknowns see them as constants.
    """

    def __init__(self, num: int, n: int, w_smooth: float) -> None:
        self.num, self.n, self.w_smooth = num, n, w_smooth
        # Each block sits in the top half of a zero-padded (2n, n) slab, so one strided view
        # reads the lower band, ab[k, t n + j] = A_t[j + k, j], without a scatter: rows past the
        # block land in the padding, which stays zero across solves.
        self._slab = np.zeros((num, 2 * n, n))
        self._count = _smooth_diag_count(num)[:, None] * w_smooth

    def solve(self, blocks: np.ndarray, rhs: np.ndarray, damping: float = 0.0,
              fixed: np.ndarray | None = None) -> np.ndarray:
        """The solution x, shape (T, n)."""
        num, n = self.num, self.n
        diag = self._slab[:, :n]
        diag[...] = blocks
        idx = np.arange(n)
        diag[:, idx, idx] += damping + self._count
        if fixed is not None and fixed.any():
            t_idx, i_idx = np.nonzero(fixed)
            diag[t_idx, i_idx, :] = 0.0
            diag[t_idx, :, i_idx] = 0.0
            diag[t_idx, i_idx, i_idx] = 1.0
            rhs = np.where(fixed, 0.0, rhs)
        st = self._slab.strides
        band = np.lib.stride_tricks.as_strided(self._slab, shape=(n + 1, num, n),
                                               strides=(st[1], st[0], st[1] + st[2]))
        ab = band.reshape(n + 1, num * n)
        coupling = np.full((num, n), -self.w_smooth)
        coupling[-1] = 0.0
        if fixed is not None:
            coupling[:-1][fixed[:-1] | fixed[1:]] = 0.0
        ab[n] = coupling.reshape(-1)
        try:
            sol = solveh_banded(ab, rhs.reshape(-1), lower=True, check_finite=False)
        except np.linalg.LinAlgError as error:
            raise LwbcError(f"retargeting normal equations are not positive definite ({error})") from None
        return sol.reshape(num, n)


def solve_smoothed_normal_equations(blocks: np.ndarray, w_smooth: float, rhs: np.ndarray,
                                    fixed: np.ndarray | None = None) -> np.ndarray:
    """One-off :class:`SmoothedNormalSolver` solve (no damping)."""
    return SmoothedNormalSolver(blocks.shape[0], blocks.shape[1], w_smooth).solve(blocks, rhs, fixed=fixed)


def _smooth_diag_count(num: int) -> np.ndarray:
    """Diagonal of S^T S per frame: 1 at both ends, 2 inside (0 for a single frame)."""
    count = np.full(num, 2.0)
    count[[0, -1]] = 1.0
    return count if num > 1 else np.zeros(1)


def smoothed_normal_matrix_dense(blocks: np.ndarray, w_smooth: float) -> np.ndarray:
    """The same matrix as :func:`solve_smoothed_normal_equations` solves, dense (for checking)."""
    num, n = blocks.shape[0], blocks.shape[1]
    s = np.kron(np.eye(num - 1, num, 1) - np.eye(num - 1, num), np.eye(n))
    dense = w_smooth * s.T @ s
    for t in range(num):
        dense[t * n:(t + 1) * n, t * n:(t + 1) * n] += blocks[t]
    return dense
