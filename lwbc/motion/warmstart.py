"""A continuous initial guess for the whole-sequence retargeting: frame by frame, each frame
starting from the previous frame's solution.

The whole-sequence solve starts every frame from the home pose. Where a target can be reached on
two branches of the arm's inverse kinematics (an arm raised overhead: through the front, or the
shoulder swung round its yaw limit), frames far from home can settle on another branch than
their neighbours, and the solution flips between them in a frame or two while the hand stays
put. Solving the frames in order, each warm-started from the one before, follows one branch
continuously; the whole-sequence solve then refines that guess, staying on the branch.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from lwbc.motion.lm import integrate_qpos
from lwbc.motion.scaling import POS_TARGETS, RetargetTargets


def frame_targets(targets: RetargetTargets, frames: np.ndarray) -> RetargetTargets:
    """The targets of the given frames only (every per-frame array sliced)."""
    def pick(value: object) -> object:
        if isinstance(value, np.ndarray) and value.ndim >= 1 and value.shape[0] == targets.num_frames:
            return value[frames]
        return value
    return dataclasses.replace(targets, **{f.name: pick(getattr(targets, f.name)) for f in dataclasses.fields(targets)})


def max_joint_step(qpos: np.ndarray) -> float:
    """Largest change of any joint angle between consecutive frames (rad)."""
    return float(np.abs(np.diff(qpos[:, 7:], axis=0)).max(initial=0.0))


def sequential_guess(retargeter, targets: RetargetTargets, stride: int = 2, iterations: int = 4,
                     damping: float = 1e-2) -> np.ndarray:
    """(T, nq) configurations solved frame by frame (every ``stride``-th frame, in order, each
    from the previous solution moved with the pelvis target), interpolated in between."""
    num = targets.num_frames
    frames = np.unique(np.r_[np.arange(0, num, stride), num - 1])
    guess = retargeter.initial_guess(targets)
    pelvis = targets.pos_w[:, POS_TARGETS.index("pelvis")]
    solved = np.empty((frames.size, guess.shape[1]))
    q = guess[frames[0]].copy()
    eye = np.eye(retargeter.nv)
    for k, t in enumerate(frames):
        if k:
            q[:3] += pelvis[t] - pelvis[frames[k - 1]]
        one = frame_targets(targets, np.array([t]))
        for _ in range(iterations):
            kin = retargeter.kinematics(q[None], jacobians=True)
            f, err = retargeter.residuals(kin, one)
            jac = retargeter.data_jacobian(kin, one, err)[0]
            grad = jac.T @ f[0]
            fixed = retargeter.pressed_limits(q[None], grad[None])[0]
            a = jac.T @ jac + damping * eye
            a[fixed, :], a[:, fixed] = 0.0, 0.0
            a[fixed, fixed] = 1.0
            step = np.linalg.solve(a, np.where(fixed, 0.0, -grad))
            q = retargeter.project(integrate_qpos(q[None], step[None]))[0]
        solved[k] = q
    out = guess.copy()
    for i in range(out.shape[1]):
        if i not in (3, 4, 5, 6):
            out[:, i] = np.interp(np.arange(num), frames, solved[:, i])
    if frames.size > 1:
        rot = Rotation.from_quat(solved[:, 3:7], scalar_first=True)
        out[:, 3:7] = Slerp(frames, rot)(np.arange(num)).as_quat(scalar_first=True)
    else:
        out[:, 3:7] = solved[0, 3:7]
    return out
