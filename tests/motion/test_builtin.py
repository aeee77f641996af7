"""The built-in procedural motion library: coverage, captions, and physical plausibility per motion."""

from __future__ import annotations

import re
import time

import numpy as np
import pytest

from lwbc.errors import LwbcError
from lwbc.motion.balance import body_zmp
from lwbc.motion.builtin import GENERATOR_VERSION, builtin_mirror_pairs, builtin_motion_names, builtin_motions
from lwbc.motion.check import polygon_margin
from lwbc.motion.gait import make_gait_cfg
from lwbc.motion.procedural import (
    ANKLE_HEIGHT_M, FOREARM_M, GRAVITY_MPS2, SHIN_M, THIGH_M, UPPER_ARM_M, sole_points_w,
)
from lwbc.motion.skeleton import JOINT_INDEX as J
from lwbc.motion.skeleton import SMPL_PARENTS, HumanMotion, mirror_human_joints

FPS = 50.0
CONTACT_M = 0.003
REQUIRED = (
    "stand_still", "walk_forward_slow", "walk_forward", "walk_forward_brisk", "walk_backward",
    "side_step_left", "side_step_right", "shuffle_left_then_right", "shuffle_right_then_left",
    "turn_left", "turn_right", "turn_around", "run_forward", "walk_then_stop", "wave_right_hand",
    "wave_left_hand", "wave_both_hands", "raise_right_arm", "raise_left_arm", "raise_both_arms",
    "clap", "squat", "bow", "kick_right", "step_in_place", "jump_in_place",
)
FLIGHT_MOTIONS = ("run_forward", "jump_in_place")
GESTURES = ("stand_still", "wave_right_hand", "wave_left_hand", "wave_both_hands", "raise_right_arm",
            "raise_left_arm", "raise_both_arms", "clap", "bow")
WALKS = ("walk_forward_slow", "walk_forward", "walk_forward_brisk", "walk_backward", "walk_then_stop")


@pytest.fixture(scope="module")
def lib() -> dict[str, HumanMotion]:
    """The library at 50 fps, built once for the module."""
    return {m.name: m for m in builtin_motions(FPS)}


@pytest.fixture(scope="module")
def lib_fine() -> dict[str, HumanMotion]:
    """The library at 250 fps, to tell smooth motion from velocity jumps."""
    return {m.name: m for m in builtin_motions(250.0)}


NAMES = builtin_motion_names()


def _seg_dist(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    u = np.clip(np.sum((p - a) * ab, -1) / np.maximum(np.sum(ab * ab, -1), 1e-12), 0.0, 1.0)
    return np.linalg.norm(p - (a + u[..., None] * ab), axis=-1)


def _heading(j: np.ndarray) -> np.ndarray:
    """Unwrapped body heading (rad) from the hip line."""
    d = j[:, J["left_hip"]] - j[:, J["right_hip"]]
    return np.unwrap(np.arctan2(-d[:, 0], d[:, 1]))


def _speed(m: HumanMotion) -> float:
    """Peak of the 1 s moving-average pelvis ground speed (m/s)."""
    v = np.linalg.norm(np.diff(m.joints_w[:, 0, :2], axis=0), axis=-1) * m.fps
    k = int(m.fps)
    return float(np.convolve(v, np.ones(k) / k, "valid").max())


def _local_pose(j: np.ndarray) -> np.ndarray:
    """Joints relative to the pelvis ground point, in the body heading frame."""
    yaw = _heading(j)
    c, s = np.cos(-yaw), np.sin(-yaw)
    rel = j - j[:, :1] * np.array([1.0, 1.0, 0.0])
    return np.stack([c[:, None] * rel[..., 0] - s[:, None] * rel[..., 1],
                     s[:, None] * rel[..., 0] + c[:, None] * rel[..., 1], rel[..., 2]], -1)


# ---------------------------------------------------------------- catalogue

def test_count_and_required_motions_present() -> None:
    """The library must cover every motion the experiments command by name."""
    assert len(NAMES) >= 24
    assert set(REQUIRED) <= set(NAMES)


def test_names_unique_snake_case() -> None:
    """Names key the motion library, so they must be unique identifiers."""
    assert len(set(NAMES)) == len(NAMES)
    assert all(re.fullmatch(r"[a-z][a-z0-9_]*", n) for n in NAMES)


def test_captions_and_labels(lib: dict[str, HumanMotion]) -> None:
    """Each motion needs 2-3 distinct captions (text variety for the student) and a valid label."""
    all_caps = [c for m in lib.values() for c in m.captions]
    assert len(set(all_caps)) == len(all_caps)
    for m in lib.values():
        assert 2 <= len(m.captions) <= 3
        assert all(c == c.lower() and c.startswith(("a person", "someone")) for c in m.captions)
    assert {n for n, m in lib.items() if m.difficulty == "hard"} >= {"run_forward", "jump_in_place", "kick_right"}
    assert lib["stand_still"].difficulty == "easy"
    assert "a person shuffles from left to right, then shuffles back to the left" in lib["shuffle_right_then_left"].captions


def test_durations_and_frame_rate(lib: dict[str, HumanMotion]) -> None:
    """Clips of 4-10 s at the requested rate keep episodes comparable."""
    for m in lib.values():
        assert 4.0 <= m.duration_s <= 10.0 and m.fps == FPS


def test_provenance(lib: dict[str, HumanMotion]) -> None:
    """The library header must say where each clip came from."""
    for m in lib.values():
        assert m.source["loader"] == "builtin" and m.source["generator_version"] == GENERATOR_VERSION == 2


def test_deterministic(lib: dict[str, HumanMotion]) -> None:
    """Two builds must be bit-identical, or cached libraries and results drift."""
    again = {m.name: m for m in builtin_motions(FPS)}
    for n, m in lib.items():
        assert np.array_equal(m.joints_w, again[n].joints_w)


def test_same_motion_at_any_fps(lib: dict[str, HumanMotion]) -> None:
    """Sampling at 100 fps must hit the same poses at shared instants (a continuous-time motion)."""
    fast = {m.name: m for m in builtin_motions(100.0)}
    for n, m in lib.items():
        assert np.allclose(fast[n].joints_w[::2][: m.num_frames], m.joints_w, atol=1e-6)


def test_library_is_fast() -> None:
    """The library is rebuilt by every motion-build command, so it must stay quick (this
    process's CPU time: on a shared machine the wall clock also counts the other processes)."""
    t0 = time.process_time()
    builtin_motions(FPS)
    assert time.process_time() - t0 < 1.0


def test_bad_gait_rejected() -> None:
    """A gait whose swing outlasts two steps has no stance; it must be refused with the rule broken."""
    with pytest.raises(LwbcError, match="swing"):
        make_gait_cfg(0.3, 0.7, 0.05)


def test_bad_fps_rejected() -> None:
    """A nonsensical frame rate must fail with a clear message, not a traceback deep in numpy."""
    with pytest.raises(LwbcError, match="fps"):
        builtin_motions(0.0)


# ---------------------------------------------------------------- per-motion plausibility

@pytest.mark.parametrize("name", NAMES)
def test_rigid_skeleton(lib: dict[str, HumanMotion], name: str) -> None:
    """Bone lengths must be constant (a rigid body), with the documented limb lengths."""
    j = lib[name].joints_w
    lengths = np.stack([np.linalg.norm(j[:, i] - j[:, p], axis=-1) for i, p in enumerate(SMPL_PARENTS) if p >= 0], 1)
    assert np.max(lengths.max(0) - lengths.min(0)) < 1e-6
    for child, parent, length in (("left_knee", "left_hip", THIGH_M), ("right_ankle", "right_knee", SHIN_M),
                                  ("left_elbow", "left_shoulder", UPPER_ARM_M), ("right_wrist", "right_elbow", FOREARM_M)):
        assert np.allclose(np.linalg.norm(j[:, J[child]] - j[:, J[parent]], axis=-1), length, atol=1e-9)


@pytest.mark.parametrize("name", NAMES)
def test_feet_above_floor_and_no_sliding(lib: dict[str, HumanMotion], name: str) -> None:
    """Soles never sink into the floor and a sole point touching it does not slide (< 2 cm/s)."""
    m = lib[name]
    j, soles = m.joints_w, sole_points_w(m.joints_w)
    assert soles[..., 2].min() > -1e-9
    for jn in ("left_ankle", "right_ankle"):
        assert j[:, J[jn], 2].min() >= ANKLE_HEIGHT_M - 0.03
    for jn in ("left_foot", "right_foot"):
        assert j[:, J[jn], 2].min() >= 0.01
    touching = (soles[:-1, ..., 2] < CONTACT_M) & (soles[1:, ..., 2] < CONTACT_M)
    speed = np.linalg.norm(np.diff(soles[..., :2], axis=0), axis=-1) * m.fps
    assert speed[touching].max(initial=0.0) < 0.02


@pytest.mark.parametrize("name", NAMES)
def test_starts_and_ends_standing_at_rest(lib: dict[str, HumanMotion], name: str) -> None:
    """Every clip begins and ends in the relaxed standing pose, at rest (the shared 'standing' code)."""
    m = lib[name]
    stand = _local_pose(lib["stand_still"].joints_w[:1])[0]
    pose = _local_pose(m.joints_w[[0, -1]])
    assert np.abs(pose - stand).max() < 0.01
    soles = sole_points_w(m.joints_w[[0, -1]])
    assert np.abs(soles[..., 2]).max() < 1e-6
    vel = np.abs(np.diff(m.joints_w[[0, 1, -2, -1]], axis=0)[[0, 2]]).max() * m.fps
    assert vel < 0.01


@pytest.mark.parametrize("name", NAMES)
def test_knees_bend_forward_never_hyperextend(lib: dict[str, HumanMotion], name: str) -> None:
    """Knees keep a bend (no locking or hyper-extension) and bend towards the front of the leg."""
    j = lib[name].joints_w
    yaw = _heading(j)
    forward = np.stack([np.cos(yaw), np.sin(yaw), np.full_like(yaw, 0.3)], -1)
    for s in ("left", "right"):
        hip, knee, ankle = j[:, J[s + "_hip"]], j[:, J[s + "_knee"]], j[:, J[s + "_ankle"]]
        thigh, shin = knee - hip, ankle - knee
        cos = np.sum(thigh * shin, -1) / (THIGH_M * SHIN_M)
        flex = np.degrees(np.arccos(np.clip(cos, -1, 1)))
        assert flex.min() > 10.0 and flex.max() < 125.0
        line = ankle - hip
        off = knee - hip - (np.sum((knee - hip) * line, -1) / np.sum(line * line, -1))[:, None] * line
        assert np.all(np.sum(off * forward, -1) > 0)
        assert np.all(hip[:, 2] - knee[:, 2] > -0.02)


@pytest.mark.parametrize("name", NAMES)
def test_smooth_no_velocity_jumps(lib: dict[str, HumanMotion], lib_fine: dict[str, HumanMotion], name: str) -> None:
    """Accelerations stay bounded and do not grow with frame rate (a velocity jump would scale with fps)."""
    def peak(m: HumanMotion) -> float:
        return float((np.linalg.norm(np.diff(m.joints_w, 2, axis=0), axis=-1) * m.fps**2).max())
    coarse, fine = peak(lib[name]), peak(lib_fine[name])
    assert coarse < (80.0 if lib[name].difficulty == "easy" else 160.0)
    assert fine < 1.6 * coarse + 1.0


@pytest.mark.parametrize("name", NAMES)
def test_supported_body(lib: dict[str, HumanMotion], name: str) -> None:
    """Only runs and jumps leave the ground; whenever a foot is down the body's zero-moment point
    (G1-like point masses) lies on the support (within 1 cm of the soles' heel-toe lines; within
    3 cm in 95 % of the frames for the agile clips, whose take-offs and landings straddle frames).

    (The pelvis itself is no balance criterion for a gait: in single support the centre of mass
    sways past the stance foot while the ZMP stays on it.)"""
    m = lib[name]
    j, soles = m.joints_w, sole_points_w(m.joints_w)
    airborne = np.all(soles[..., 2] > CONTACT_M, axis=(1, 2))
    assert airborne.any() == (name in FLIGHT_MOTIONS)
    zmp = body_zmp(j, 1.0 / m.fps)[0]
    margins = np.array([polygon_margin(soles[k][soles[k][..., 2] < CONTACT_M][:, :2], zmp[k])
                        for k in range(j.shape[0]) if not airborne[k]])
    if m.difficulty == "hard":
        assert np.mean(margins > -0.03) >= 0.95
    else:
        assert margins.min() > -0.01, f"ZMP {-margins.min():.3f} m off the support"


@pytest.mark.parametrize("name", NAMES)
def test_limbs_clear_of_body(lib: dict[str, HumanMotion], name: str) -> None:
    """Hands and elbows stay out of the torso and thighs, elbows bend naturally, feet never collide."""
    j = lib[name].joints_w
    spine = [J[n] for n in ("pelvis", "spine1", "spine2", "spine3", "neck")]
    for limb in ("left_wrist", "right_wrist", "left_elbow", "right_elbow"):
        d = np.min([_seg_dist(j[:, J[limb]], j[:, a], j[:, b]) for a, b in zip(spine[:-1], spine[1:])], axis=0)
        assert d.min() > 0.15
    for hand in ("left_wrist", "right_wrist"):
        for s in ("left", "right"):
            assert _seg_dist(j[:, J[hand]], j[:, J[s + "_hip"]], j[:, J[s + "_knee"]]).min() > 0.12
    gap = np.linalg.norm(j[:, J["left_ankle"], :2] - j[:, J["right_ankle"], :2], axis=-1)
    assert gap.min() > 0.10
    for s in ("left", "right"):
        upper = j[:, J[s + "_elbow"]] - j[:, J[s + "_shoulder"]]
        fore = j[:, J[s + "_wrist"]] - j[:, J[s + "_elbow"]]
        flex = np.degrees(np.arccos(np.clip(np.sum(upper * fore, -1) / (UPPER_ARM_M * FOREARM_M), -1, 1)))
        assert flex.min() > 10.0 and flex.max() < 130.0, "elbows keep a natural bend"


@pytest.mark.parametrize("name", NAMES)
def test_upright_torso(lib: dict[str, HumanMotion], name: str) -> None:
    """The torso stays upright (bows and squats excepted) and the head above the shoulders."""
    j = lib[name].joints_w
    axis = j[:, J["neck"]] - j[:, J["pelvis"]]
    tilt = np.degrees(np.arctan2(np.linalg.norm(axis[:, :2], axis=-1), axis[:, 2]))
    assert tilt.max() < (60.0 if name in ("bow", "squat") else 15.0)
    assert np.all(j[:, J["head"], 2] > j[:, J["left_shoulder"], 2])


# ---------------------------------------------------------------- symmetry

@pytest.mark.parametrize("pair", builtin_mirror_pairs())
def test_mirror_pairs_exact(lib: dict[str, HumanMotion], pair: tuple[str, str]) -> None:
    """Left/right variants must be exact mirror images (the latent space's lateral symmetry)."""
    a, b = pair
    assert np.abs(lib[a].joints_w - mirror_human_joints(lib[b].joints_w)).max() < 1e-9


def test_mirror_pairs_cover_lateral_motions() -> None:
    """Every required left/right motion is paired with its mirror."""
    pairs = set(builtin_mirror_pairs())
    for a, b in (("side_step_right", "side_step_left"), ("shuffle_right_then_left", "shuffle_left_then_right"),
                 ("turn_right", "turn_left"), ("wave_left_hand", "wave_right_hand"),
                 ("raise_left_arm", "raise_right_arm")):
        assert (a, b) in pairs or (b, a) in pairs


# ---------------------------------------------------------------- what each motion does

@pytest.mark.parametrize(("name", "low", "high"), [
    ("walk_forward_slow", 0.5, 0.75), ("walk_forward", 0.95, 1.25), ("walk_forward_brisk", 1.35, 1.7),
    ("walk_backward", 0.35, 0.7), ("run_forward", 1.6, 3.1), ("side_step_left", 0.3, 0.5),
    ("walk_then_stop", 0.95, 1.25),
])
def test_locomotion_speed(lib: dict[str, HumanMotion], name: str, low: float, high: float) -> None:
    """Cruising speeds match human walking/running so captions like 'slowly' mean something.

    The run is a quick jog (1.75 m/s in the skeleton's units, 1.36 m/s for the G1): a faster run
    swings the G1's knees past 8 rad/s."""
    assert low <= _speed(lib[name]) <= high


def test_travel_directions(lib: dict[str, HumanMotion]) -> None:
    """Forward, backward and sideways motions go where their captions say."""
    def disp(n: str) -> np.ndarray:
        j = lib[n].joints_w
        return j[-1, 0, :2] - j[0, 0, :2]
    assert disp("walk_forward")[0] > 3.0 and disp("walk_backward")[0] < -1.5
    assert disp("side_step_left")[1] > 1.0 and disp("side_step_right")[1] < -1.0
    y = lib["shuffle_left_then_right"].joints_w[:, 0, 1]
    assert y.max() > 0.5 and abs(y[-1]) < 0.05
    for n in ("stand_still", "step_in_place", "turn_left", "turn_around", "jump_in_place", "clap"):
        assert np.linalg.norm(disp(n)) < 0.03


def test_walk_then_stop_ends_still(lib: dict[str, HumanMotion]) -> None:
    """'Walk then stop' must hold still for the last two seconds."""
    j = lib["walk_then_stop"].joints_w
    assert np.abs(np.diff(j[-100:], axis=0)).max() * FPS < 0.05


@pytest.mark.parametrize(("name", "angle_deg"), [
    ("turn_left", 90.0), ("turn_right", -90.0), ("turn_around", 180.0), ("walk_turn_left", 90.0),
    ("walk_turn_right", -90.0), ("walk_forward", 0.0),
])
def test_turn_angles(lib: dict[str, HumanMotion], name: str, angle_deg: float) -> None:
    """Turns rotate the heading by the captioned angle."""
    yaw = _heading(lib[name].joints_w)
    assert abs(np.degrees(yaw[-1] - yaw[0]) - angle_deg) < 3.0


@pytest.mark.parametrize("name", ["walk_forward_slow", "walk_forward", "walk_forward_brisk", "run_forward"])
def test_gait_looks_human(lib: dict[str, HumanMotion], name: str) -> None:
    """Arms swing against the legs, the pelvis sways with the steps and bobs a little.

    The bob is smaller than a human's (from 3 mm): the G1's gait keeps the pelvis height nearly
    constant (knees bent), which keeps the cart-table balance model, and the G1, accurate."""
    j = lib[name].joints_w
    cruise = slice(int(2.2 * FPS), int(4.4 * FPS))
    legs = j[cruise, J["left_ankle"], 0] - j[cruise, J["right_ankle"], 0]
    arms = j[cruise, J["left_wrist"], 0] - j[cruise, J["right_wrist"], 0]
    assert np.corrcoef(legs, arms)[0, 1] < -0.8
    bob = np.ptp(j[cruise, 0, 2])
    assert 0.003 < bob < 0.07
    # the body sways from foot to foot by less than half the stance width (the ankles' distance)
    sway = np.ptp(j[cruise, 0, 1])
    width = np.median(np.abs(j[cruise, J["left_ankle"], 1] - j[cruise, J["right_ankle"], 1]))
    assert 0.005 < sway < 0.5 * width


def test_run_has_ballistic_flight_and_lean(lib: dict[str, HumanMotion]) -> None:
    """Running has flight phases where the pelvis falls at g (the skeleton's g: 9.81 / G1_SCALE,
    so the G1 falls at 9.81 after retargeting), and a slight forward torso lean."""
    for name in FLIGHT_MOTIONS:
        j = lib[name].joints_w
        air = np.all(sole_points_w(j)[..., 2] > CONTACT_M, axis=(1, 2))
        mid = air[:-2] & air[1:-1] & air[2:]
        assert mid.sum() >= 4
        acc_z = np.diff(j[:, 0, 2], 2) * FPS**2
        assert np.allclose(acc_z[mid], -GRAVITY_MPS2, atol=0.3)
    def lean(j: np.ndarray) -> np.ndarray:
        axis = j[:, J["neck"]] - j[:, J["pelvis"]]
        return np.degrees(np.arctan2(axis[:, 0], axis[:, 2]))
    extra = lean(lib["run_forward"].joints_w[int(2.5 * FPS):int(4 * FPS)]) - lean(lib["stand_still"].joints_w[:1])
    assert 3.0 < extra.mean() < 15.0


def test_jump_height(lib: dict[str, HumanMotion]) -> None:
    """Jumps rise 10-15 cm: enough to fly, within the G1's ability."""
    z = lib["jump_in_place"].joints_w[:, 0, 2]
    assert 0.10 <= z.max() - z[0] <= 0.15


def test_step_in_place_lifts_feet(lib: dict[str, HumanMotion]) -> None:
    """Stepping in place lifts each foot clearly without travelling."""
    j = lib["step_in_place"].joints_w
    for s in ("left_ankle", "right_ankle"):
        assert j[:, J[s], 2].max() - ANKLE_HEIGHT_M > 0.08


@pytest.mark.parametrize(("name", "arms"), [
    ("wave_right_hand", ("right",)), ("wave_left_hand", ("left",)), ("wave_both_hands", ("left", "right")),
])
def test_wave(lib: dict[str, HumanMotion], name: str, arms: tuple[str, ...]) -> None:
    """Waving holds the hand above the shoulder and swings it side to side several times."""
    j = lib[name].joints_w
    hold = slice(int(1.8 * FPS), int(4.4 * FPS))
    for s in ("left", "right"):
        raised = np.all(j[hold, J[s + "_wrist"], 2] > j[hold, J[s + "_shoulder"], 2] + 0.1)
        assert raised == (s in arms)
    for s in arms:
        y = j[hold, J[s + "_wrist"], 1]
        turns = np.sum(np.diff(np.sign(np.diff(y))) != 0)
        assert np.ptp(y) > 0.12 and turns >= 6


@pytest.mark.parametrize(("name", "arms"), [
    ("raise_right_arm", ("right",)), ("raise_left_arm", ("left",)), ("raise_both_arms", ("left", "right")),
])
def test_raise_arm_overhead(lib: dict[str, HumanMotion], name: str, arms: tuple[str, ...]) -> None:
    """Raising an arm takes the hand above the head; the other arm stays down."""
    j = lib[name].joints_w
    for s in ("left", "right"):
        top = (j[:, J[s + "_wrist"], 2] - j[:, J["head"], 2]).max()
        assert (top > 0.1) == (s in arms)


def test_clap_hands_meet_in_front_of_chest(lib: dict[str, HumanMotion]) -> None:
    """Clapping brings the wrists together repeatedly in front of the chest."""
    j = lib["clap"].joints_w
    gap = np.linalg.norm(j[:, J["left_wrist"]] - j[:, J["right_wrist"]], axis=-1)
    close = gap < 0.08
    assert gap.min() > 0.03 and np.sum(np.diff(close.astype(int)) == 1) >= 4
    mid = 0.5 * (j[close, J["left_wrist"]] + j[close, J["right_wrist"]])
    assert np.all(mid[:, 0] - j[close, J["spine3"], 0] > 0.2)
    assert np.all((mid[:, 2] > j[close, J["spine2"], 2]) & (mid[:, 2] < j[close, J["neck"], 2]))


def test_squat_and_bow_depth(lib: dict[str, HumanMotion]) -> None:
    """The squat lowers the pelvis ~25 cm and the bow tips the torso ~40 degrees."""
    z = lib["squat"].joints_w[:, 0, 2]
    assert 0.18 < z[0] - z.min() < 0.32
    j = lib["bow"].joints_w
    axis = j[:, J["neck"]] - j[:, J["pelvis"]]
    assert 30.0 < np.degrees(np.arctan2(axis[:, 0], axis[:, 2])).max() < 60.0


def test_kick_height_and_planted_foot(lib: dict[str, HumanMotion]) -> None:
    """The kick reaches forward below hip height while the standing foot stays put."""
    j = lib["kick_right"].joints_w
    ankle = j[:, J["right_ankle"]]
    assert 0.45 < ankle[:, 2].max() < j[:, J["right_hip"], 2].min()
    assert ankle[:, 0].max() - ankle[0, 0] > 0.4
    assert np.abs(j[:, J["left_ankle"]] - j[0, J["left_ankle"]]).max() < 1e-9
