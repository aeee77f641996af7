"""Command fidelity: did a text-only rollout do what the command says? Pure functions of trajectories.

A *behaviour signature* (:func:`compute_signature`) summarises a span of motion (arrays with a
leading time axis, one frame every ``dt_s``) in numbers a person would check:

- **travel**: net pelvis displacement ``(travel_fwd_m, travel_left_m)`` in the heading frame of the
  span's first frame (x forward, y left), its norm ``travel_m`` and ``speed_m_per_s`` (norm over the
  span's duration), and the largest leftward / rightward excursion ``max_left_m`` / ``max_right_m``;
- **yaw_change_deg**: unwrapped pelvis heading change, last frame minus first (+ = to the left);
- **hand heights**: 95th percentile over the span of each hand keypoint's height above the pelvis
  (resting hands hang about 0.15 m below it, a raised hand is 0.5-0.7 m above);
- **foot heights**: 95th percentile of each foot keypoint above the span's floor level (its lowest
  foot-keypoint height), so a kick shows as one foot high;
- **pelvis**: ``pelvis_height_range_m`` (95th minus 5th percentile), ``pelvis_dip_m`` (first frame
  minus 5th percentile: a squat) and ``pelvis_rise_m`` (95th percentile minus first frame: a jump),
  both at least 0;
- **forward_lean_deg**: 95th percentile of the pelvis pitch (ZYX Euler, + = leaning forward) minus
  the first frame's (a bow leans about 30 degrees);
- **touchdowns_per_s**: foot touchdowns (swing-to-contact transitions of either foot) per second;
  contacts come from the caller or from :func:`detect_foot_contacts` (a foot is in contact below
  :data:`CONTACT_ON_M` above the floor level and leaves it above :data:`CONTACT_OFF_M`; the
  hysteresis keeps a foot resting on the floor from chattering, and a shuffle that never lifts a
  foot by 2 cm counts no steps);
- **fallen_share**: share of frames flagged fallen.

The percentiles make the peaks robust to a single-frame spike. :data:`FAMILIES` (the one place that
says which built-in clips show a behaviour and which checks matter for it) maps each command
*family* to its reference clips and checks. A rollout's signature is compared with the signature
of each reference clip over the same duration (:func:`compare_signatures`); the best-matching clip
of the family is reported (:func:`best_match`). Every check has an error ``e >= 0`` and a tolerance
``tau``: it passes when ``e <= tau`` and scores ``max(0, 1 - e / (2 tau))`` (1 for a perfect
match, 0.5 at the pass boundary, 0 at twice the tolerance):

==================  ======================================================  ==========================
check               error e                                                 tolerance tau
==================  ======================================================  ==========================
upright             share of frames fallen (score 1 without a fall, else    0 (any fall fails)
                    (1 - e) / 2)
travel_direction    angle (deg) between net travel vectors; 180 when the    45 deg (cosine >= 0.71)
                    rollout moved less than :data:`MIN_TRAVEL_M`
travel_distance     abs(ln r), r = rollout travel along the reference       ln 2 (r in [0.5, 2])
                    direction / reference travel (r <= 0: infinite)
stay_in_place       travel beyond the reference's (m)                       0.3 m
lateral_excursion   distance between (max_left, max_right) pairs (m)        max(0.15 m, half the ref)
yaw_change          abs(yaw change - reference's) (deg): a turn the wrong   max(30 deg, half the ref)
                    way errs by more than the reference's own turn
stepping            ref >= 0.5 /s: abs(ln(rate / ref rate)); else the rate  ln 2; 0.5 touchdowns/s
left/right_hand     abs(hand height - reference's) (m)                      0.15 m
left/right_foot     abs(foot height - reference's) (m)                      max(0.05 m, half the ref)
pelvis_dip / rise   abs(dip - reference's) / abs(rise - reference's) (m)    max(0.04 m, half the ref)
forward_lean        abs(lean - reference's) (deg)                           max(10 deg, half the ref)
==================  ======================================================  ==========================

``travel_direction`` and ``travel_distance`` do not apply when the reference itself travels less
than :data:`MIN_REFERENCE_TRAVEL_M` over the span (a direction is then undefined); a check that does
not apply is left out of the score. ``command_fidelity`` is the score of the worst applicable check
(a command is only as well followed as its least-met aspect: a turn never made scores 0 however
still the robot stood), so it is at least 0.5 exactly when the command *passes*, i.e. when every
applicable check passes. So "walk forward" that stands still fails on travel and stepping, walking
backward fails on direction, and "turn left" that turns right fails on yaw.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from lwbc.errors import LwbcError, choices_message

CONTACT_ON_M = 0.01
"""A foot keypoint below this height above the floor level starts a contact."""
CONTACT_OFF_M = 0.02
"""A foot keypoint above this height ends a contact (hysteresis)."""
MIN_TRAVEL_M = 0.05
"""Below this net travel a rollout has no travel direction."""
MIN_REFERENCE_TRAVEL_M = 0.1
"""Below this net travel the reference has no direction: the travel direction / distance checks do not apply."""
STEPPING_REF_PER_S = 0.5
"""A reference with fewer touchdowns per second counts as standing (the rollout must not step either)."""
PEAK_PERCENTILE = 95.0
LOW_PERCENTILE = 5.0

LOCOMOTION: tuple[str, ...] = ("upright", "travel_direction", "travel_distance", "yaw_change", "stepping")
TURNING: tuple[str, ...] = ("upright", "yaw_change", "stay_in_place", "stepping")
HANDS: tuple[str, ...] = ("upright", "left_hand", "right_hand", "stay_in_place", "yaw_change")
ALL_CHECKS: tuple[str, ...] = ("upright", "travel_direction", "travel_distance", "stay_in_place", "lateral_excursion",
                               "yaw_change", "stepping", "left_hand", "right_hand", "left_foot", "right_foot",
                               "pelvis_dip", "pelvis_rise", "forward_lean")


@dataclass(frozen=True)
class Family:
    """A command family: the reference clips that show the behaviour and the checks that matter for it."""

    clips: tuple[str, ...]
    checks: tuple[str, ...]


FAMILIES: dict[str, Family] = {
    # standing still: nothing moves (a bow or a kick is not standing still)
    "stand_still": Family(("stand_still",), ("upright", "stay_in_place", "yaw_change", "stepping", "left_hand",
                                             "right_hand", "left_foot", "right_foot", "pelvis_dip", "forward_lean")),
    "walk_forward": Family(("walk_forward", "walk_forward_slow", "walk_forward_brisk"), LOCOMOTION),
    "walk_then_stop": Family(("walk_then_stop",), LOCOMOTION),
    "walk_backward": Family(("walk_backward",), LOCOMOTION),
    "run_forward": Family(("run_forward",), LOCOMOTION),
    "side_step_left": Family(("side_step_left",), LOCOMOTION),
    "side_step_right": Family(("side_step_right",), LOCOMOTION),
    "shuffle_left_then_right": Family(("shuffle_left_then_right",), ("upright", "lateral_excursion", "yaw_change",
                                                                     "stepping")),
    "shuffle_right_then_left": Family(("shuffle_right_then_left",), ("upright", "lateral_excursion", "yaw_change",
                                                                     "stepping")),
    "turn_left": Family(("turn_left",), TURNING),
    "turn_right": Family(("turn_right",), TURNING),
    "turn_around": Family(("turn_around",), TURNING),
    "walk_turn_left": Family(("walk_turn_left",), LOCOMOTION),
    "walk_turn_right": Family(("walk_turn_right",), LOCOMOTION),
    "step_in_place": Family(("step_in_place",), ("upright", "stay_in_place", "yaw_change", "stepping")),
    "wave_right_hand": Family(("wave_right_hand",), HANDS),
    "wave_left_hand": Family(("wave_left_hand",), HANDS),
    "wave_both_hands": Family(("wave_both_hands",), HANDS),
    "raise_right_arm": Family(("raise_right_arm",), HANDS),
    "raise_left_arm": Family(("raise_left_arm",), HANDS),
    "raise_both_arms": Family(("raise_both_arms",), HANDS),
    "clap": Family(("clap",), HANDS),
    "squat": Family(("squat",), ("upright", "pelvis_dip", "stay_in_place")),
    "bow": Family(("bow",), ("upright", "forward_lean", "pelvis_dip", "stay_in_place")),
    "kick_right": Family(("kick_right",), ("upright", "left_foot", "right_foot", "stay_in_place")),
    "kick_left": Family(("kick_left",), ("upright", "left_foot", "right_foot", "stay_in_place")),
    "jump_in_place": Family(("jump_in_place",), ("upright", "pelvis_rise", "pelvis_dip", "stay_in_place")),
}
"""Command family -> reference clips of the built-in library (lwbc.motion.builtin) and checks."""


def family_spec(name: str, clip_names: list[str] | tuple[str, ...] = ()) -> Family:
    """The family ``name``: a :data:`FAMILIES` entry, or any clip of ``clip_names`` as a one-clip family
    with every check (a clip outside the table, e.g. from a BVH library, is its own family)."""
    if name in FAMILIES:
        return FAMILIES[name]
    if name in clip_names:
        return Family((name,), ALL_CHECKS)
    raise LwbcError(choices_message("command family", name, sorted(FAMILIES)) + " (or the name of a library clip)")


def family_of_clip(clip: str) -> str:
    """The family whose reference clips include ``clip`` (the clip itself when no family lists it)."""
    for name, fam in FAMILIES.items():
        if clip in fam.clips:
            return name
    return clip


@dataclass(frozen=True)
class Signature:
    """Behaviour signature of a span of motion (see the module docstring)."""

    duration_s: float
    travel_fwd_m: float
    travel_left_m: float
    travel_m: float
    speed_m_per_s: float
    max_left_m: float
    max_right_m: float
    yaw_change_deg: float
    left_hand_height_m: float
    right_hand_height_m: float
    left_foot_height_m: float
    right_foot_height_m: float
    pelvis_height_range_m: float
    pelvis_dip_m: float
    pelvis_rise_m: float
    forward_lean_deg: float
    touchdowns_per_s: float
    fallen_share: float

    def to_dict(self) -> dict[str, float]:
        """JSON-ready form (unit-suffixed keys)."""
        return {k: float(v) for k, v in asdict(self).items()}


def detect_foot_contacts(foot_height_m: np.ndarray, on_m: float = CONTACT_ON_M,
                         off_m: float = CONTACT_OFF_M) -> np.ndarray:
    """(T, F) contact flags from foot heights (T, F) above the floor, with hysteresis (see the module docstring)."""
    h = np.asarray(foot_height_m, np.float64)
    out = np.zeros(h.shape, bool)
    state = h[0] < off_m if len(h) else np.zeros(h.shape[1:], bool)
    for t in range(len(h)):
        state = np.where(state, h[t] <= off_m, h[t] < on_m)
        out[t] = state
    return out


def count_touchdowns(contact: np.ndarray) -> int:
    """Swing-to-contact transitions summed over feet of contact flags (T, F); the first frame is no touchdown."""
    c = np.asarray(contact, bool)
    return int(np.sum(c[1:] & ~c[:-1]))


def _euler_zyx(quat_wxyz: np.ndarray) -> np.ndarray:
    """(T, 3) yaw, pitch, roll (rad) of (T, 4) wxyz quaternions."""
    q = np.asarray(quat_wxyz, np.float64)
    return Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_euler("ZYX")


def compute_signature(pelvis_pos_w: np.ndarray, pelvis_quat_wxyz: np.ndarray, hand_pos_w: np.ndarray,
                      foot_pos_w: np.ndarray, dt_s: float, fallen: np.ndarray | None = None,
                      foot_contact: np.ndarray | None = None) -> Signature:
    """Signature of a span: pelvis (T, 3) and orientation (T, 4, wxyz), left/right hands (T, 2, 3) and
    feet (T, 2, 3) in the world frame, frame spacing ``dt_s``; ``fallen`` (T,) and ``foot_contact``
    (T, 2) optional (no fall; contacts from the foot heights)."""
    pelvis = np.asarray(pelvis_pos_w, np.float64)
    hands, feet = np.asarray(hand_pos_w, np.float64), np.asarray(foot_pos_w, np.float64)
    n = len(pelvis)
    if n < 2 or hands.shape != (n, 2, 3) or feet.shape != (n, 2, 3) or np.shape(pelvis_quat_wxyz) != (n, 4):
        raise LwbcError(f"a behaviour signature needs >= 2 frames of pelvis (T, 3), quaternions (T, 4), hands and "
                        f"feet (T, 2, 3); got {pelvis.shape}, {np.shape(pelvis_quat_wxyz)}, {hands.shape}, "
                        f"{feet.shape}")
    if not dt_s > 0:
        raise LwbcError(f"dt_s must be > 0, got {dt_s}")
    euler = _euler_zyx(pelvis_quat_wxyz)
    yaw, pitch = np.unwrap(euler[:, 0]), euler[:, 1]
    c, s = math.cos(yaw[0]), math.sin(yaw[0])
    rel = pelvis[:, :2] - pelvis[0, :2]
    fwd, left = c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1]
    duration = (n - 1) * dt_s
    travel = math.hypot(fwd[-1], left[-1])
    z = pelvis[:, 2]
    hand_h = hands[:, :, 2] - z[:, None]
    foot_h = feet[:, :, 2] - feet[:, :, 2].min()
    contact = detect_foot_contacts(foot_h) if foot_contact is None else np.asarray(foot_contact, bool)
    fell = np.zeros(n, bool) if fallen is None else np.asarray(fallen, bool)
    hi, lo = np.percentile(z, PEAK_PERCENTILE), np.percentile(z, LOW_PERCENTILE)
    return Signature(
        duration_s=duration, travel_fwd_m=float(fwd[-1]), travel_left_m=float(left[-1]), travel_m=travel,
        speed_m_per_s=travel / duration, max_left_m=float(max(0.0, left.max())),
        max_right_m=float(max(0.0, -left.min())), yaw_change_deg=math.degrees(yaw[-1] - yaw[0]),
        left_hand_height_m=float(np.percentile(hand_h[:, 0], PEAK_PERCENTILE)),
        right_hand_height_m=float(np.percentile(hand_h[:, 1], PEAK_PERCENTILE)),
        left_foot_height_m=float(np.percentile(foot_h[:, 0], PEAK_PERCENTILE)),
        right_foot_height_m=float(np.percentile(foot_h[:, 1], PEAK_PERCENTILE)),
        pelvis_height_range_m=float(hi - lo), pelvis_dip_m=float(max(0.0, z[0] - lo)),
        pelvis_rise_m=float(max(0.0, hi - z[0])),
        forward_lean_deg=math.degrees(float(np.percentile(pitch, PEAK_PERCENTILE)) - pitch[0]),
        touchdowns_per_s=count_touchdowns(contact) / duration, fallen_share=float(np.mean(fell)))


@dataclass(frozen=True)
class CheckResult:
    """One check of a rollout's signature against a reference signature."""

    name: str
    value: float
    """The rollout's quantity (units of the check)."""
    reference: float
    error: float
    tolerance: float
    score: float
    """In [0, 1]."""
    passed: bool
    applicable: bool

    def to_dict(self) -> dict[str, object]:
        """JSON-ready form (infinite errors become None)."""
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in asdict(self).items()}


def _result(name: str, value: float, reference: float, error: float, tolerance: float,
            applicable: bool = True) -> CheckResult:
    score = max(0.0, 1.0 - error / (2.0 * tolerance)) if math.isfinite(error) else 0.0
    return CheckResult(name, float(value), float(reference), float(error), float(tolerance), float(score),
                       bool(error <= tolerance), applicable)


def _relative(name: str, value: float, reference: float, floor: float) -> CheckResult:
    """abs(value - reference) against max(floor, half the reference's magnitude)."""
    return _result(name, value, reference, abs(value - reference), max(floor, 0.5 * abs(reference)))


def _log_ratio(value: float, reference: float) -> float:
    return abs(math.log(value / reference)) if value > 0 else math.inf


def run_check(name: str, sig: Signature, ref: Signature) -> CheckResult:
    """Check ``name`` (one of :data:`ALL_CHECKS`) of ``sig`` against ``ref`` (table in the module docstring)."""
    if name == "upright":
        fell = sig.fallen_share > 0.0
        return CheckResult(name, sig.fallen_share, ref.fallen_share, sig.fallen_share, 0.0,
                           0.5 * (1.0 - sig.fallen_share) if fell else 1.0, not fell, True)
    d, d_ref = np.array([sig.travel_fwd_m, sig.travel_left_m]), np.array([ref.travel_fwd_m, ref.travel_left_m])
    moves = ref.travel_m >= MIN_REFERENCE_TRAVEL_M
    if name == "travel_direction":
        if sig.travel_m < MIN_TRAVEL_M or not moves:
            angle = 180.0
        else:
            angle = math.degrees(math.acos(float(np.clip(d @ d_ref / (sig.travel_m * ref.travel_m), -1.0, 1.0))))
        ref_angle = math.degrees(math.atan2(d_ref[1], d_ref[0]))
        return _result(name, math.degrees(math.atan2(d[1], d[0])), ref_angle, angle, 45.0, moves)
    if name == "travel_distance":
        along = float(d @ d_ref / ref.travel_m) if moves else 0.0
        error = _log_ratio(along, ref.travel_m) if moves else math.inf
        return _result(name, along, ref.travel_m, error, math.log(2.0), moves)
    if name == "stay_in_place":
        return _result(name, sig.travel_m, ref.travel_m, max(0.0, sig.travel_m - ref.travel_m), 0.3)
    if name == "lateral_excursion":
        e = math.hypot(sig.max_left_m - ref.max_left_m, sig.max_right_m - ref.max_right_m)
        return _result(name, sig.max_left_m - sig.max_right_m, ref.max_left_m - ref.max_right_m, e,
                       max(0.15, 0.5 * math.hypot(ref.max_left_m, ref.max_right_m)))
    if name == "yaw_change":
        return _relative(name, sig.yaw_change_deg, ref.yaw_change_deg, 30.0)
    if name == "stepping":
        rate, ref_rate = sig.touchdowns_per_s, ref.touchdowns_per_s
        if ref_rate >= STEPPING_REF_PER_S:
            return _result(name, rate, ref_rate, _log_ratio(rate, ref_rate), math.log(2.0))
        return _result(name, rate, ref_rate, rate, STEPPING_REF_PER_S)
    if name in ("left_hand", "right_hand"):
        attr = f"{name}_height_m"
        return _result(name, getattr(sig, attr), getattr(ref, attr), abs(getattr(sig, attr) - getattr(ref, attr)),
                       0.15)
    if name in ("left_foot", "right_foot"):
        return _relative(name, getattr(sig, f"{name}_height_m"), getattr(ref, f"{name}_height_m"), 0.05)
    if name in ("pelvis_dip", "pelvis_rise"):
        return _relative(name, getattr(sig, f"{name}_m"), getattr(ref, f"{name}_m"), 0.04)
    if name == "forward_lean":
        return _relative(name, sig.forward_lean_deg, ref.forward_lean_deg, 10.0)
    raise LwbcError(choices_message("fidelity check", name, ALL_CHECKS))


@dataclass(frozen=True)
class Fidelity:
    """A rollout's signature compared with one reference clip's."""

    reference_clip: str
    command_fidelity: float
    """Score of the worst applicable check, in [0, 1] (>= 0.5 exactly when the command passed)."""
    passed: bool
    """Every applicable check passed."""
    checks: tuple[CheckResult, ...]

    def check_passes(self) -> dict[str, float]:
        """Check name -> 1.0 passed / 0.0 failed / NaN not applicable."""
        return {c.name: (float(c.passed) if c.applicable else math.nan) for c in self.checks}

    def to_dict(self) -> dict[str, object]:
        """JSON-ready form."""
        return {"reference_clip": self.reference_clip, "command_fidelity": self.command_fidelity,
                "passed": self.passed, "checks": [c.to_dict() for c in self.checks]}


def compare_signatures(sig: Signature, ref: Signature, checks: tuple[str, ...], reference_clip: str = "") -> Fidelity:
    """Run ``checks`` of ``sig`` against ``ref`` and combine them (see the module docstring)."""
    results = tuple(run_check(name, sig, ref) for name in checks)
    used = [c for c in results if c.applicable]
    if not used:
        raise LwbcError(f"no fidelity check applies among {', '.join(checks)}")
    return Fidelity(reference_clip, float(min(c.score for c in used)), all(c.passed for c in used), results)


def best_match(sig: Signature, references: dict[str, Signature], checks: tuple[str, ...]) -> Fidelity:
    """The comparison with the family's reference clip that passes, with the highest fidelity (first on ties)."""
    if not references:
        raise LwbcError("command fidelity needs at least one reference clip of the family")
    results = [compare_signatures(sig, ref, checks, name) for name, ref in references.items()]
    return max(results, key=lambda f: (f.passed, f.command_fidelity))


__all__ = ["CONTACT_ON_M", "CONTACT_OFF_M", "MIN_TRAVEL_M", "MIN_REFERENCE_TRAVEL_M", "STEPPING_REF_PER_S",
           "ALL_CHECKS", "Family", "FAMILIES", "family_spec", "family_of_clip", "Signature", "detect_foot_contacts",
           "count_touchdowns", "compute_signature", "CheckResult", "run_check", "Fidelity", "compare_signatures",
           "best_match"]
