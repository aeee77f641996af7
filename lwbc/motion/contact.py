"""Foot contacts of captured clips: flat plants and heel and toe pivots, as a robot makes them.

A human foot in contact lands on its heel, rolls flat, lifts its heel and pushes off from its
toes. Copying the captured foot as it is gives a robot foot that floats and slides (marker
placement, skin motion, a floor that is not quite flat); pinning it flat for the whole contact
makes it too short for the leg at heel strike and at push-off (the human lengthens the leg by
rolling the foot), and the pelvis then lags and catches up with a jolt. So each contact of each
foot (:func:`contact_runs`: the target foot's lowest sole point low and slow) becomes, in the
robot's terms (:func:`contact_targets`):

- a **flat plant** over the frames where the foot is nearly flat: the sole on the floor at the
  run's median position and heading;
- before it, a **heel pivot**: the foot pitched toe-up as the human's is, turning about the heel
  point of the plant;
- after it, a **toe pivot**: pitched toe-down, turning about the plant's toe point.

A contact with no flat frames (a run's forefoot strike) is one pivot about whichever end is
lower, at its median position. A foot slow and a few centimetres above the floor for a long time
(resting on its heel, hovering) is a flat plant as well: a robot cannot stand on the edge of its
sole for seconds, and a still foot just above the floor floats.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import binary_closing, binary_opening

from lwbc.motion.footlock import standing_runs
from lwbc.motion.procedural import smootherstep


@dataclass(frozen=True)
class ContactCfg:
    """Thresholds of the contact model (see the module notes)."""

    height_m: float = 0.02
    """A target foot whose lowest sole point is lower than this ..."""
    speed_m_per_s: float = 0.35
    """... and moves slower than this horizontally is in contact."""
    flat_tilt_rad: float = 0.1
    """A contact frame whose foot is tilted less than this is flat."""
    min_s: float = 0.06
    """Shorter contacts are ignored (a swinging foot brushing the floor)."""
    gap_s: float = 0.06
    """Gaps shorter than this inside a contact are closed."""
    rock_height_m: float = 0.05
    """A slow foot this close to the floor but not in contact ..."""
    rock_speed_m_per_s: float = 0.2
    """... (slower than this) ..."""
    rock_min_s: float = 0.3
    """... for this long is planted flat."""


def _runs_at_least(mask: np.ndarray, frames: int) -> np.ndarray:
    """``mask`` (T,) without its runs shorter than ``frames`` (the clip's ends count as continuing)."""
    if frames <= 1:
        return mask
    padded = np.r_[np.repeat(mask[:1], frames), mask, np.repeat(mask[-1:], frames)]
    return binary_opening(padded, structure=np.ones(frames, dtype=bool))[frames:-frames]


def _close_gaps(mask: np.ndarray, frames: int) -> np.ndarray:
    if frames <= 1:
        return mask
    padded = np.r_[np.repeat(mask[:1], frames), mask, np.repeat(mask[-1:], frames)]
    return binary_closing(padded, structure=np.ones(frames, dtype=bool))[frames:-frames]


def _yaw_pitch(rot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return np.arctan2(rot[..., 1, 0], rot[..., 0, 0]), np.arcsin(np.clip(-rot[..., 2, 0], -1.0, 1.0))


def yaw_pitch_frames(yaw: np.ndarray, pitch: np.ndarray) -> np.ndarray:
    """Rotations Rz(yaw) Ry(pitch), (..., 3, 3): a roll-free foot frame, pitch toe-down positive."""
    cy, sy, cp, sp = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch)
    zero = np.zeros_like(yaw)
    return np.stack([np.stack([cy * cp, -sy, cy * sp], -1), np.stack([sy * cp, cy, sy * sp], -1),
                     np.stack([-sp, zero, cp], -1)], -2)


def _circular_median(angles: np.ndarray) -> float:
    centre = np.angle(np.mean(np.exp(1j * angles)))
    return float(centre + np.median(np.angle(np.exp(1j * (angles - centre)))))


@dataclass(frozen=True)
class SoleGeometry:
    """A foot's sole in its own frame, relative to the ankle pitch link origin."""

    keypoint_f: np.ndarray
    """(3,) the foot keypoint."""
    points_f: np.ndarray
    """(K, 3) the lowest points of the sole capsules."""

    @property
    def toe_f(self) -> np.ndarray:
        """The frontmost sole point (the toe-pivot point)."""
        return self.points_f[np.argmax(self.points_f[:, 0] - 1e-3 * np.abs(self.points_f[:, 1]))]

    @property
    def heel_f(self) -> np.ndarray:
        """The rearmost sole point (the heel-pivot point)."""
        return self.points_f[np.argmin(self.points_f[:, 0] + 1e-3 * np.abs(self.points_f[:, 1]))]

    @property
    def rest_z(self) -> float:
        """Height of the keypoint when the flat sole rests on the floor."""
        return float(self.keypoint_f[2] - self.points_f[:, 2].min())


def contact_runs(keypoint_pos_w: np.ndarray, rot: np.ndarray, sole: SoleGeometry, fps: float,
                 cfg: ContactCfg) -> tuple[np.ndarray, np.ndarray]:
    """(contact (T,), flat (T,)) of one target foot (keypoint ``keypoint_pos_w`` (T, 3), orientation ``rot``
    (T, 3, 3)): its lowest sole point low and slow; flat where also nearly level, or where it
    rests slowly just above the floor for long (see the module notes)."""
    ankle = keypoint_pos_w - rot @ sole.keypoint_f
    points = ankle[:, None] + np.einsum("tij,kj->tki", rot, sole.points_f)
    low_idx = np.argmin(points[..., 2], axis=1)
    rows = np.arange(points.shape[0])
    low = points[rows, low_idx]
    # speed of the material point that is lowest now (a rolling foot's pivot barely moves)
    step = np.gradient(points[..., :2], axis=0)[rows, low_idx]
    speed = np.linalg.norm(step, axis=-1) * fps
    tilt = np.arccos(np.clip(rot[:, 2, 2], -1.0, 1.0))
    contact = (low[:, 2] < cfg.height_m) & (speed < cfg.speed_m_per_s)
    contact = _runs_at_least(_close_gaps(contact, round(cfg.gap_s * fps)), round(cfg.min_s * fps))
    ankle_speed = np.linalg.norm(np.gradient(ankle[:, :2], axis=0), axis=-1) * fps
    hovering = ~contact & (ankle_speed < cfg.rock_speed_m_per_s) & (low[:, 2] < cfg.rock_height_m)
    resting = _runs_at_least(_close_gaps(hovering, round(cfg.gap_s * fps)) & ~contact,
                             round(cfg.rock_min_s * fps))
    flat = (contact & (tilt < cfg.flat_tilt_rad)) | resting
    return contact | resting, flat


def contact_targets(keypoint_pos_w: np.ndarray, rot: np.ndarray, contact: np.ndarray, flat: np.ndarray,
                    sole: SoleGeometry, ramp_frames: int = 4) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Keypoint (T, 3) and orientation (T, 3, 3) targets of one foot over its contact frames
    (elsewhere: unchanged), and the pivot of each frame (T,): 0 flat or no contact, +1 toe,
    -1 heel (see the module notes). A pivot next to a flat plant starts (ends) level: the human
    foot's pitch where the plant ends (begins) fades in over ``ramp_frames`` frames."""
    keypoint_out, rot_out = keypoint_pos_w.copy(), rot.copy()
    pivot = np.zeros(keypoint_pos_w.shape[0], dtype=np.int8)
    yaw, pitch = _yaw_pitch(rot)
    toe, heel = sole.toe_f - sole.keypoint_f, sole.heel_f - sole.keypoint_f
    for a, b in standing_runs(contact, 1):
        flat_idx = a + np.flatnonzero(flat[a:b])
        heading = _circular_median(yaw[flat_idx] if flat_idx.size else yaw[a:b])
        if flat_idx.size:
            fa, fb = int(flat_idx[0]), int(flat_idx[-1]) + 1
            r0 = yaw_pitch_frames(np.array(heading), np.array(0.0))
            keypoint0 = np.r_[np.median(keypoint_pos_w[fa:fb, :2], axis=0), sole.rest_z]
            keypoint_out[fa:fb], rot_out[fa:fb] = keypoint0, r0
            phases = ((a, fa, -1, keypoint0 + r0 @ heel, fa - 1), (fb, b, 1, keypoint0 + r0 @ toe, fb))
        else:
            side = 1 if np.median(pitch[a:b]) > 0.0 else -1
            lever = toe if side > 0 else heel
            ends = keypoint_pos_w[a:b] + np.einsum("tij,j->ti", rot[a:b], lever)
            anchor = np.r_[np.median(ends[:, :2], axis=0), 0.0]
            phases = ((a, b, side, anchor, None),)
        for start, stop, side, anchor, level in phases:
            if stop <= start:
                continue
            p = pitch[start:stop].copy()
            if level is not None:
                # continuous with the plant: the pitch the human foot has where it stops being
                # flat is taken off, and given back over the ramp
                k = np.arange(start, stop)
                u = np.clip(np.abs(k - level) / max(ramp_frames, 1), 0.0, 1.0)
                p -= pitch[level] * (1.0 - smootherstep(u))
            # toe pivot: pitched toe-down (pitch >= 0); heel pivot: toe-up (pitch <= 0)
            p = np.maximum(p, 0.0) if side > 0 else np.minimum(p, 0.0)
            r = yaw_pitch_frames(np.full(stop - start, heading), p)
            lever = toe if side > 0 else heel
            keypoint_out[start:stop] = anchor - np.einsum("tij,j->ti", r, lever)
            rot_out[start:stop] = r
            pivot[start:stop] = side
    return keypoint_out, rot_out, pivot
