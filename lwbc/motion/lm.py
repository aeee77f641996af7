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
    """Solves (blockdiag(blocks) + damping I + w_smooth S1^T S1 + w_accel S2^T S2) x = rhs.

    ``blocks`` is (T, n, n) symmetric positive semi-definite, ``rhs`` (T, n); S1 is the
    first-difference matrix [-I I; -I I; ...] and S2 the second-difference matrix
    [I -2I I; ...], so the matrix is banded with half-bandwidth n (2n with S2: the coupling
    blocks are multiples of I) and a banded Cholesky (LAPACK pbsv) solves it in O(T n^3).
    ``fixed`` (T, n) marks unknowns held at zero (joints pressed against a limit): their rows and
    columns are removed, so the other unknowns see them as constants.
    """

    def __init__(self, num: int, n: int, w_smooth: float, w_accel: float = 0.0) -> None:
        self.num, self.n, self.w_smooth, self.w_accel = num, n, w_smooth, w_accel
        # Each block sits in the top half of a zero-padded (2n, n) slab, so one strided view
        # reads the lower band, ab[k, t n + j] = A_t[j + k, j], without a scatter: rows past the
        # block land in the padding, which stays zero across solves.
        self._slab = np.zeros((num, 2 * n, n))
        d0, d1, d2 = difference_gram_diagonals(num)
        self._count = (w_smooth * d0[0] + w_accel * d0[1])[:, None]
        self._coupling1 = np.zeros(num)
        self._coupling1[:-1] = w_smooth * d1[0] + w_accel * d1[1]
        self._coupling2 = np.zeros(num)
        self._coupling2[:max(num - 2, 0)] = w_accel * d2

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
        coupling1 = np.repeat(self._coupling1[:, None], n, axis=1)
        if fixed is not None:
            coupling1[:-1][fixed[:-1] | fixed[1:]] = 0.0
        if self.w_accel > 0.0 and num > 2:
            ab = np.zeros((2 * n + 1, num * n))
            ab[:n] = band[:n].reshape(n, num * n)
            coupling2 = np.repeat(self._coupling2[:, None], n, axis=1)
            if fixed is not None:
                coupling2[:-2][fixed[:-2] | fixed[2:]] = 0.0
            ab[2 * n] = coupling2.reshape(-1)
        else:
            ab = band.reshape(n + 1, num * n)
        ab[n] = coupling1.reshape(-1)
        try:
            sol = solveh_banded(ab, rhs.reshape(-1), lower=True, check_finite=False)
        except np.linalg.LinAlgError as error:
            raise LwbcError(f"retargeting normal equations are not positive definite ({error})") from None
        return sol.reshape(num, n)


def solve_smoothed_normal_equations(blocks: np.ndarray, w_smooth: float, rhs: np.ndarray,
                                    fixed: np.ndarray | None = None, w_accel: float = 0.0) -> np.ndarray:
    """One-off :class:`SmoothedNormalSolver` solve (no damping)."""
    return SmoothedNormalSolver(blocks.shape[0], blocks.shape[1], w_smooth, w_accel).solve(blocks, rhs, fixed=fixed)


def difference_gram_diagonals(num: int) -> tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray],
                                                  np.ndarray]:
    """Diagonals of S1^T S1 and S2^T S2 for T frames: ((d0_1, d0_2), (d1_1, d1_2), d2_2), where
    d0 is the main diagonal (T,), d1 the first off-diagonal (T-1,) and d2 the second (T-2,)."""
    ones1, ones2 = np.ones(max(num - 1, 0)), np.ones(max(num - 2, 0))
    d0_1 = np.convolve(ones1, [1.0, 1.0]) if num > 1 else np.zeros(num)
    d0_2 = np.convolve(ones2, [1.0, 4.0, 1.0]) if num > 2 else np.zeros(num)
    d1_1 = -ones1
    d1_2 = np.convolve(ones2, [-2.0, -2.0]) if num > 2 else np.zeros(max(num - 1, 0))
    return (d0_1, d0_2), (d1_1, d1_2), ones2


def second_difference(diff: np.ndarray) -> np.ndarray:
    """Second tangent differences (T-2, nv) from first differences (T-1, nv)."""
    return np.diff(diff, axis=0)


def smoothed_normal_matrix_dense(blocks: np.ndarray, w_smooth: float, w_accel: float = 0.0) -> np.ndarray:
    """The same matrix as :func:`solve_smoothed_normal_equations` solves, dense (for checking)."""
    num, n = blocks.shape[0], blocks.shape[1]
    s1 = np.kron(np.eye(num - 1, num, 1) - np.eye(num - 1, num), np.eye(n))
    s2 = np.kron(np.eye(num - 2, num) - 2 * np.eye(num - 2, num, 1) + np.eye(num - 2, num, 2), np.eye(n))
    dense = w_smooth * s1.T @ s1 + w_accel * s2.T @ s2
    for t in range(num):
        dense[t * n:(t + 1) * n, t * n:(t + 1) * n] += blocks[t]
    return dense
