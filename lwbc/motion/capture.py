"""Motion capture made performable: cleaning captured joints and conditioning their targets.

Built-in clips are generated from footstep plans, so their feet are flat, still and on the
floor by construction. Captured clips (BVH files) are not, and retargeting them as they are gives
references no robot can perform (measured on the 13 CMU clips: stance feet floating 8-21 mm,
hip yaw flipping at 20-154 rad/s, ZMP estimates jumping by decimetres between frames). The
causes and what is done about each:

- **Marker noise and glitches.** Captured joints jitter by millimetres and some frames jump by
  centimetres (a swapped or occluded marker). Differentiated twice, millimetres at 50 Hz are
  metres per second squared: the ZMP and the stance detection see only noise. The joints are
  median-filtered over ``median_s`` (removes glitches of a few frames, keeps edges) and
  low-passed with a zero-phase Butterworth filter at ``lowpass_hz`` (:func:`smooth_capture`),
  the usual treatment of gait capture in biomechanics.
- **Hip-yaw flips.** Two causes, both removed by the foot frames (:func:`capture_foot_frames`):
  at toe-off the human foot points further down than the G1's ankle pitch allows (0.52 rad), and
  the solver rotated the leg a quarter turn in hip yaw so the ankle roll added pitch, on either
  side; and a heading-pitch foot frame turns half round when a swinging foot points down and back,
  which the leg followed. The foot pitch target is kept inside the ankle's range relative to the
  target shin, and the frame is built from the toe direction and the pelvis's lateral axis. A weak
  prior pulls each hip yaw towards the human foot's heading relative to the pelvis
  (:func:`leg_twist`, ``RetargetCfg.w_hip_yaw``).
- **Stance feet that float or slide.** Each foot's contacts become flat plants and heel or toe
  pivots on the floor (:mod:`lwbc.motion.contact`), held with weights that make the pelvis give
  way rather than the foot; a one-sided floor term keeps every sole point out of the floor
  (``RetargetCfg.w_floor``), so the body is never lifted out of it afterwards. Where a foot in
  contact is further from its hip than the leg reaches, the upper body comes down a little
  (:func:`settle_drop`).
- **A ZMP outside the feet.** The pelvis path is re-planned by :mod:`lwbc.motion.capture_balance`.

Every clip treated this way records ``capture_version`` in its statistics; a change here bumps
:data:`CAPTURE_VERSION`, and libraries built from BVH folders carry it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
from scipy.ndimage import (
    binary_dilation,
    gaussian_filter1d,
    maximum_filter1d,
    median_filter,
)

from lwbc.errors import LwbcError
from lwbc.motion.contact import (
    ContactCfg,
    SoleGeometry,
    contact_runs,
    contact_targets,
    yaw_pitch_frames,
)
from lwbc.motion.footlock import blend_runs
from lwbc.motion.skeleton import JOINT_INDEX, HumanMotion

CAPTURE_VERSION = 2
"""Version of the treatment of captured clips (this module, :mod:`lwbc.motion.contact` and
:mod:`lwbc.motion.capture_balance`); version 1 is the plain retargeting that came before. Cached
BVH libraries are keyed on it."""

CAPTURED_LOADERS: tuple[str, ...] = ("bvh",)
"""Loaders whose motions are motion capture and get this treatment."""

SIDES: tuple[str, ...] = ("left", "right")


@dataclass(frozen=True)
class CaptureCfg:
    """How captured motions are cleaned and their targets conditioned."""

    median_s: float = 0.05
    """Window of the median filter that removes glitches lasting a few frames."""
    lowpass_hz: float = 6.0
    """Cut-off of the zero-phase 4th-order Butterworth low-pass on the joint positions."""
    ankle_margin_rad: float = 0.05
    """The foot pitch target stays this far inside the ankle pitch range (relative to the shin)."""
    contact: ContactCfg = field(default_factory=ContactCfg)
    """When a foot is in contact, flat or pivoting (:mod:`lwbc.motion.contact`)."""
    blend_s: float = 0.08
    """Ramp of a foot's targets into and out of a contact."""
    pivot_ramp_s: float = 0.15
    """A heel or toe pivot next to a flat plant takes this long to reach the human foot's pitch
    (a foot slapping flat within a frame or two would spin the ankle faster than the check allows)."""
    plant_pos_gain: float = 1000.0
    """Factor on the position weight of a foot in contact."""
    plant_ori_gain: float = 100.0
    """Factor on the orientation weight of a foot planted flat."""
    pivot_ori_gain: float = 10.0
    """Factor on the orientation weight of a foot pivoting on its heel or toe (its pitch follows
    the human's, within the ankle's range; held hard, it would leave the legs no freedom in
    double support)."""
    swing_ori_gain: float = 0.3
    """Least factor on a foot's orientation weight anywhere (the target pitch is reachable; a
    swinging foot left free to pitch dips its long toe into the floor)."""
    reach: float = 0.99
    """Share of the leg's length (hip to ankle) a foot in contact may be away from its hip; where
    the scaled human's pelvis is higher, the upper body is lowered (:func:`settle_upper_body`)."""
    settle_s: float = 0.1
    """Smoothing (standard deviation) of that lowering, after a running maximum over twice it."""
    pelvis_gain: float = 10.0
    """Factor on the pelvis's horizontal position weight: the horizontal path of the pelvis is
    the balance stage's to set, and held loosely, it jolts whenever a contact begins or ends."""
    pelvis_z_gain: float = 0.01
    """Factor on the pelvis's vertical position weight: with feet in contact, the pelvis height
    is where the solver puts what the scaled human leaves (the robot's legs cannot reach every
    pose)."""
    hip_yaw_limit_rad: float = 0.6
    """The hip-yaw prior's reference (the human foot's heading relative to the pelvis) is
    clipped to this: a human leg twists little more."""
    w_hip_yaw: float = 0.05
    """``RetargetCfg.w_hip_yaw`` for captured clips."""
    w_accel: float = 1.0
    """``RetargetCfg.w_accel`` for captured clips: the low-pass on the solution that keeps the
    residual errors' frame-to-frame jitter out of the accelerations."""
    w_floor: float = 1e4
    """``RetargetCfg.w_floor`` for captured clips."""
    balance: bool = True
    """Correct the pelvis so the ZMP stays over the feet (:mod:`lwbc.motion.capture_balance`)."""
    balance_iterations: int = 4
    """Corrections at most (each one solve of the clip)."""
    balance_margin_m: float = 0.015
    """The corrected ZMP is aimed this far inside the support polygon."""
    balance_model_hz: float = 10.0
    """Low-pass on the part of the ZMP the pelvis's cart-table model does not explain."""
    balance_base_hz: float = 4.0
    """Low-pass on the base's height and orientation, which the balance stage holds."""

    def __post_init__(self) -> None:
        for name in ("median_s", "lowpass_hz", "plant_pos_gain", "plant_ori_gain", "pelvis_gain",
                     "hip_yaw_limit_rad"):
            if not getattr(self, name) > 0:
                raise LwbcError(f"CaptureCfg.{name} must be positive, got {getattr(self, name)}")


def is_captured(motion: HumanMotion) -> bool:
    """True for motion capture (a loader in :data:`CAPTURED_LOADERS`)."""
    return str(motion.source.get("loader", "")) in CAPTURED_LOADERS


def smooth_capture(joints_w: np.ndarray, fps: float, cfg: CaptureCfg) -> np.ndarray:
    """(T, J, 3) joints median-filtered over ``cfg.median_s`` and low-passed at ``cfg.lowpass_hz``
    (zero phase, so contacts keep their timing)."""
    out = np.asarray(joints_w, dtype=np.float64)
    size = round(cfg.median_s * fps) | 1
    if size > 1 and out.shape[0] > size:
        out = median_filter(out, size=(size, 1, 1), mode="nearest")
    nyquist = 0.5 * fps
    if cfg.lowpass_hz < nyquist:
        from scipy.signal import butter, filtfilt  # here: scipy.signal alone takes 0.7 s to import

        b, a = butter(4, cfg.lowpass_hz / nyquist)
        pad = min(3 * max(len(a), len(b)), out.shape[0] - 1)
        if pad > 0:
            out = filtfilt(b, a, out, axis=0, padtype="odd", padlen=pad)
    return out


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def stance_pitch(ankle_w: np.ndarray, toe_w: np.ndarray) -> float:
    """The human foot's own pitch (toe down positive) when it is lowest: the ankle sits above the
    toe joint even when the foot is flat, by an amount that differs per skeleton."""
    d = toe_w - ankle_w
    pitch = np.arctan2(-d[:, 2], np.linalg.norm(d[:, :2], axis=1))
    height = ankle_w[:, 2]
    return float(np.median(pitch[height <= np.quantile(height, 0.2) + 0.02]))


def capture_foot_frames(ankle_w: np.ndarray, toe_w: np.ndarray, left_w: np.ndarray, neutral_rad: float,
                        knee_t: np.ndarray, ankle_t: np.ndarray, pitch_range: tuple[float, float],
                        margin_rad: float) -> np.ndarray:
    """Foot target orientations (T, 3, 3) of a captured clip.

    x follows the human ankle-to-toe direction less its stance pitch ``neutral_rad``, y the
    horizontal part of ``left_w`` (the pelvis's left axis) made orthogonal to x. Unlike a
    heading-pitch-roll construction, this frame does not turn half round when a swinging foot
    points down and back (a running stride's heel kick), which the solver would follow with a
    quarter turn of hip yaw. The pitch relative to the target shin (``knee_t`` to ``ankle_t``) is
    then kept ``margin_rad`` inside the ankle's pitch range: past it (a toe-off pointed further
    than the G1's ankle bends) the solver would trade hip yaw for ankle roll, either way, and flip.
    """
    hint = left_w * np.array([1.0, 1.0, 0.0])
    x = _unit(toe_w - ankle_w)
    y = _unit(hint - np.sum(hint * x, axis=-1, keepdims=True) * x)
    up = np.cross(x, y)
    x = np.cos(neutral_rad) * x + np.sin(neutral_rad) * up  # toe up by the stance pitch
    shin = _unit(ankle_t - knee_t)
    # ankle pitch a (toe down positive) with the shin: sin a = x . shin (0 when x is square to the shin)
    sin_a = np.sum(x * shin, axis=-1)
    a = np.arcsin(np.clip(sin_a, -1.0, 1.0))
    a_clip = np.clip(a, pitch_range[0] + margin_rad, pitch_range[1] - margin_rad)
    square = _unit(x - sin_a[:, None] * shin)
    x = np.where((a_clip != a)[:, None], np.cos(a_clip)[:, None] * square + np.sin(a_clip)[:, None] * shin, x)
    y = _unit(hint - np.sum(hint * x, axis=-1, keepdims=True) * x)
    return np.stack([x, y, np.cross(x, y)], axis=-1)


def leg_twist(rot_pelvis: np.ndarray, rot_feet: np.ndarray, limit_rad: float) -> np.ndarray:
    """(T, 2) heading of each foot's lateral axis relative to the pelvis's (a hip yaw's worth),
    clipped to ``limit_rad``. The lateral axis, unlike the toe direction, keeps its heading when a
    swinging foot points down."""
    def heading(y: np.ndarray) -> np.ndarray:
        return np.arctan2(-y[..., 0], y[..., 1])
    rel = heading(rot_feet[..., :, 1]) - heading(rot_pelvis[:, :, 1])[:, None]
    return np.clip(np.angle(np.exp(1j * rel)), -limit_rad, limit_rad)


def condition_targets(targets, joints_w: np.ndarray, robot, fps: float, cfg: CaptureCfg):
    """The targets of a captured clip made reachable and its feet's contacts made a robot's (see
    the module notes). ``joints_w`` is the (smoothed, resampled) human motion the targets were
    made from."""
    from lwbc.motion.scaling import ORI_TARGETS, POS_TARGETS

    pos_w, rot_w = targets.pos_w.copy(), targets.rot_w.copy()
    ori_gain = targets.ori_gain.copy()
    pos_gain = np.ones(pos_w.shape[:2]) if targets.pos_gain is None else targets.pos_gain.copy()
    feet = [POS_TARGETS.index(f"{s}_foot") for s in SIDES]
    knees = [POS_TARGETS.index(f"{s}_knee") for s in SIDES]
    foot_ori = [ORI_TARGETS.index(f"{s}_foot") for s in SIDES]
    blend = max(1, round(cfg.blend_s * fps))
    contacts, flats = [], []
    left = rot_w[:, ORI_TARGETS.index("pelvis"), :, 1]
    for i, s in enumerate(SIDES):
        sole = SoleGeometry(robot.sole_f[i], robot.sole_points_f[i])
        ankle = pos_w[:, feet[i]] - rot_w[:, foot_ori[i]] @ sole.keypoint_f
        human_ankle, human_toe = joints_w[:, JOINT_INDEX[f"{s}_ankle"]], joints_w[:, JOINT_INDEX[f"{s}_foot"]]
        rot = capture_foot_frames(human_ankle, human_toe, left, stance_pitch(human_ankle, human_toe),
                                  pos_w[:, knees[i]], ankle, robot.ankle_pitch_range, cfg.ankle_margin_rad)
        keypoint = _above_floor(ankle + rot @ sole.keypoint_f, rot, sole)
        contact, flat = contact_runs(keypoint, rot, sole, fps, cfg.contact)
        keypoint_c, rot_c, pivot = contact_targets(keypoint, rot, contact, flat, sole,
                                                   max(1, round(cfg.pivot_ramp_s * fps)))
        flat = contact & (pivot == 0)
        # into and out of each contact the correction fades over `blend` frames (no jumps)
        yaw, pitch = _yaw_pitch(rot)
        yaw_c, pitch_c = _yaw_pitch(rot_c)
        yaw_c = yaw + np.angle(np.exp(1j * (yaw_c - yaw)))
        yaw_b = blend_runs(yaw[:, None], yaw_c[:, None], contact, blend, 1)[:, 0]
        pitch_b = blend_runs(pitch[:, None], pitch_c[:, None], contact, blend, 1)[:, 0]
        near = binary_dilation(contact, structure=np.ones(2 * blend + 1, dtype=bool)) & ~contact
        rot = np.where(contact[:, None, None], rot_c, np.where(near[:, None, None], yaw_pitch_frames(yaw_b, pitch_b), rot))
        keypoint = _above_floor(blend_runs(keypoint, keypoint_c, contact, blend, 1), rot, sole)
        pos_w[:, feet[i]], rot_w[:, foot_ori[i]] = keypoint, rot
        contacts.append(contact)
        flats.append(flat)
        # weights ramp with the targets, so nothing jolts
        w = gaussian_filter1d(contact.astype(np.float64), sigma=0.4 * blend, mode="nearest")
        base = pos_gain[:, feet[i]]
        pos_gain[:, feet[i]] = base + (np.maximum(base, cfg.plant_pos_gain) - base) * w
        base = np.maximum(ori_gain[:, foot_ori[i]], cfg.swing_ori_gain)
        held = np.where(pivot != 0, cfg.pivot_ori_gain, cfg.plant_ori_gain)
        held = gaussian_filter1d(np.where(contact, held, cfg.pivot_ori_gain), sigma=0.4 * blend, mode="nearest")
        ori_gain[:, foot_ori[i]] = base + (held - base) * w
    drop = settle_drop(pos_w, rot_w[:, ORI_TARGETS.index("pelvis")], np.stack(contacts, axis=1), robot, fps, cfg)
    for name, share in UPPER_BODY.items():
        pos_w[:, POS_TARGETS.index(name), 2] -= share * drop
    pos_gain[:, POS_TARGETS.index("pelvis")] *= cfg.pelvis_gain
    axis_gain = np.ones((len(POS_TARGETS), 3))
    axis_gain[POS_TARGETS.index("pelvis"), 2] = cfg.pelvis_z_gain / cfg.pelvis_gain
    twist = leg_twist(rot_w[:, ORI_TARGETS.index("pelvis")], rot_w[:, foot_ori], cfg.hip_yaw_limit_rad)
    return dataclasses.replace(targets, pos_w=pos_w, rot_w=rot_w, ori_gain=ori_gain, pos_gain=pos_gain,
                               pos_axis_gain=axis_gain, planted=np.stack(flats, axis=1), contact=np.stack(contacts, axis=1),
                               hip_yaw_ref=twist)


UPPER_BODY: dict[str, float] = {
    "pelvis": 1.0, "torso": 1.0, "left_elbow": 1.0, "right_elbow": 1.0, "left_hand": 1.0, "right_hand": 1.0,
    "left_knee": 0.5, "right_knee": 0.5,
}
"""Position targets that move with the pelvis, and by how much (the knees halfway: the feet stay)."""


def settle_drop(pos_w: np.ndarray, rot_pelvis: np.ndarray, contact: np.ndarray, robot, fps: float,
                cfg: CaptureCfg) -> np.ndarray:
    """(T,) how far the upper body must come down so that every foot in contact is within
    ``cfg.reach`` of the leg's length from its hip. A human at the end of a step has lifted the
    heel to make the leg longer; the robot's foot stays flat, so its hips come down a little
    instead (running maximum, then smoothed, so the drop is never less than needed)."""
    from lwbc.motion.scaling import POS_TARGETS

    pelvis = pos_w[:, POS_TARGETS.index("pelvis")]
    need = np.zeros(pos_w.shape[0])
    r_max = cfg.reach * robot.leg_m
    for i, s in enumerate(SIDES):
        hip = pelvis + rot_pelvis @ robot.hip_b[i]
        foot = pos_w[:, POS_TARGETS.index(f"{s}_foot")]
        ankle = foot - np.array([0.0, 0.0, robot.sole_f[i, 2]])  # a flat foot's ankle above its keypoint
        horizontal = np.linalg.norm(hip[:, :2] - ankle[:, :2], axis=1)
        vertical = hip[:, 2] - ankle[:, 2]
        allowed = np.sqrt(np.maximum(r_max**2 - horizontal**2, 0.0))
        need = np.maximum(need, np.where(contact[:, i], np.maximum(vertical - allowed, 0.0), 0.0))
    sigma = cfg.settle_s * fps
    if sigma > 0 and need.any():
        need = gaussian_filter1d(maximum_filter1d(need, size=int(4 * sigma) | 1, mode="nearest"), sigma, mode="nearest")
    return need


def _yaw_pitch(rot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return np.arctan2(rot[..., 1, 0], rot[..., 0, 0]), np.arcsin(np.clip(-rot[..., 2, 0], -1.0, 1.0))


def _above_floor(keypoint_pos_w: np.ndarray, rot: np.ndarray, sole: SoleGeometry) -> np.ndarray:
    """Keypoint targets raised where the foot's lowest sole point would be below the floor."""
    ankle = keypoint_pos_w - rot @ sole.keypoint_f
    low = ankle[:, 2] + np.min(np.einsum("tij,kj->tki", rot, sole.points_f)[..., 2], axis=1)
    out = keypoint_pos_w.copy()
    out[:, 2] += np.maximum(0.0, -low)
    return out
