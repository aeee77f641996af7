"""BVH loader: parsing, forward kinematics, name tables, canonical frame, bad input, real CMU clips."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np
import pytest

from lwbc.errors import LwbcError
from lwbc.motion.bvh import (
    SPINE_FRACTIONS, BvhSkeleton, forward_kinematics, load_bvh, load_bvh_folder, parse_bvh,
)
from lwbc.motion.bvh_names import CMU_SCALE_M
from lwbc.motion.skeleton import JOINT_INDEX as J
from lwbc.motion.sources import read_manifest

# A generic skeleton in metres, Y up, facing +Z with the left along +X (the BVH convention):
# (node, parent, offset_m). Node names are raw CMU names; other flavours rename them.
_TREE = [
    ("root", None, (0, 0, 0)),
    ("lhipjoint", "root", (0, 0, 0)), ("lfemur", "lhipjoint", (0.09, -0.05, 0)),
    ("ltibia", "lfemur", (0, -0.42, 0)), ("lfoot", "ltibia", (0, -0.42, 0)), ("ltoes", "lfoot", (0, -0.03, 0.12)),
    ("rhipjoint", "root", (0, 0, 0)), ("rfemur", "rhipjoint", (-0.09, -0.05, 0)),
    ("rtibia", "rfemur", (0, -0.42, 0)), ("rfoot", "rtibia", (0, -0.42, 0)), ("rtoes", "rfoot", (0, -0.03, 0.12)),
    ("lowerback", "root", (0, 0, 0)), ("upperback", "lowerback", (0, 0.1, 0)), ("thorax", "upperback", (0, 0.15, 0)),
    ("lowerneck", "thorax", (0, 0.2, 0)), ("upperneck", "lowerneck", (0, 0.05, 0)),
    ("head", "upperneck", (0, 0.05, 0)),
    ("lclavicle", "thorax", (0, 0.2, 0)), ("lhumerus", "lclavicle", (0.17, 0, 0)),
    ("lradius", "lhumerus", (0.28, 0, 0)), ("lwrist", "lradius", (0.25, 0, 0)),
    ("rclavicle", "thorax", (0, 0.2, 0)), ("rhumerus", "rclavicle", (-0.17, 0, 0)),
    ("rradius", "rhumerus", (-0.28, 0, 0)), ("rwrist", "rradius", (-0.25, 0, 0)),
]
_NODES = [n for n, _, _ in _TREE]
HIP_HEIGHT_M = 0.92  # root above the floor when the legs are straight and the toes touch it

_RENAME = {
    "cmu": {},
    "motionbuilder": {
        "root": "Hips", "lhipjoint": "LHipJoint", "lfemur": "LeftUpLeg", "ltibia": "LeftLeg", "lfoot": "LeftFoot",
        "ltoes": "LeftToeBase", "rhipjoint": "RHipJoint", "rfemur": "RightUpLeg", "rtibia": "RightLeg",
        "rfoot": "RightFoot", "rtoes": "RightToeBase", "lowerback": "LowerBack", "upperback": "Spine",
        "thorax": "Spine1", "lowerneck": "Neck", "upperneck": "Neck1", "head": "Head", "lclavicle": "LeftShoulder",
        "lhumerus": "LeftArm", "lradius": "LeftForeArm", "lwrist": "LeftHand", "rclavicle": "RightShoulder",
        "rhumerus": "RightArm", "rradius": "RightForeArm", "rwrist": "RightHand"},
    "daz": {
        "root": "hip", "lhipjoint": "lButtock", "lfemur": "lThigh", "ltibia": "lShin", "lfoot": "lFoot",
        "ltoes": "lToe", "rhipjoint": "rButtock", "rfemur": "rThigh", "rtibia": "rShin", "rfoot": "rFoot",
        "rtoes": "rToe", "lowerback": "abdomen", "upperback": "chest", "thorax": "chest2",
        "lowerneck": "neckBase", "upperneck": "neck", "head": "head", "lclavicle": "lCollar",
        "lhumerus": "lShldr", "lradius": "lForeArm", "lwrist": "lHand", "rclavicle": "rCollar",
        "rhumerus": "rShldr", "rradius": "rForeArm", "rwrist": "rHand"},
}
_UNIT_M = {"cmu": CMU_SCALE_M, "motionbuilder": CMU_SCALE_M, "daz": 0.01}
ROOT_ORDER, JOINT_ORDER = "ZYX", "ZXY"


def bvh_text(frames_m_deg: np.ndarray, flavour: str = "cmu", fps: float = 60.0, declared: int | None = None) -> str:
    """Serialise the generic skeleton and (T, 6 + 3 * (J - 1)) frames (root position in metres,
    angles in degrees) as BVH text in the flavour's names and units."""
    names = {n: _RENAME[flavour].get(n, n) for n in _NODES}
    unit = _UNIT_M[flavour]
    children: dict[str | None, list[str]] = {}
    for n, p, _ in _TREE:
        children.setdefault(p, []).append(n)
    offsets = {n: np.asarray(o, float) / unit for n, _, o in _TREE}
    out = ["HIERARCHY"]

    def emit(node: str, depth: int) -> None:
        pad = "  " * depth
        kind = "ROOT" if depth == 0 else "JOINT"
        ch = (["Xposition", "Yposition", "Zposition"] if depth == 0 else []) + \
            [f"{a}rotation" for a in (ROOT_ORDER if depth == 0 else JOINT_ORDER)]
        offset = " ".join(f"{v:.6f}" for v in offsets[node])
        out.extend([f"{pad}{kind} {names[node]}", f"{pad}{{", f"{pad}  OFFSET {offset}",
                    f"{pad}  CHANNELS {len(ch)} {' '.join(ch)}"])
        for child in children.get(node, []):
            emit(child, depth + 1)
        if node not in children:
            out.extend([f"{pad}  End Site", f"{pad}  {{", f"{pad}    OFFSET 0 0 {0.05 / unit:.6f}", f"{pad}  }}"])
        out.append(f"{pad}}}")

    emit("root", 0)
    rows = frames_m_deg.copy()
    rows[:, :3] /= unit
    out += ["MOTION", f"Frames: {len(rows) if declared is None else declared}", f"Frame Time: {1.0 / fps:.6f}"]
    out += [" ".join(f"{v:.6f}" for v in row) for row in rows]
    return "\n".join(out) + "\n"


def walk_frames(num_frames: int = 60, fps: float = 60.0, yaw_deg: float = 0.0, speed_m_per_s: float = 1.0,
                lift_m: float = 0.0) -> np.ndarray:
    """A stepping motion: the root moves along its facing, legs swing forward alternately (so
    the standing foot's toe stays the lowest point), arms swing."""
    frames = np.zeros((num_frames, 6 + 3 * (len(_NODES) - 1)))
    t = np.arange(num_frames) / fps
    yaw = math.radians(yaw_deg)
    frames[:, 0] = math.sin(yaw) * speed_m_per_s * t
    frames[:, 1] = HIP_HEIGHT_M + lift_m
    frames[:, 2] = math.cos(yaw) * speed_m_per_s * t
    frames[:, 3 + ROOT_ORDER.index("Y")] = yaw_deg
    phase = np.sin(2 * np.pi * t)

    def col(node: str, axis: str) -> int:
        return 6 + 3 * (_NODES.index(node) - 1) + JOINT_ORDER.index(axis)

    frames[:, col("lfemur", "X")] = -30 * np.maximum(phase, 0)
    frames[:, col("rfemur", "X")] = -30 * np.maximum(-phase, 0)
    frames[:, col("lhumerus", "Z")] = -70 + 10 * phase
    frames[:, col("rhumerus", "Z")] = 70 - 10 * phase
    return frames


def write(tmp_path: Path, text: str, name: str = "clip.bvh") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def data_line(text: str, frame: int) -> int:
    """1-based file line of motion frame ``frame``."""
    return text.splitlines().index("MOTION") + 4 + frame


# --- forward kinematics -------------------------------------------------------------------------


def _chain(channels: tuple[str, ...]) -> BvhSkeleton:
    return BvhSkeleton(names=("a", "b", "b_end"), parents=(-1, 0, 1),
                       offsets=np.array([[0.0, 0, 0], [0, 0, 1], [0, 0, 1]]), channels=(channels, ("Yrotation",), ()))


def test_fk_applies_rotations_in_the_declared_channel_order() -> None:
    """ZXY channels mean R = Rz Rx Ry; reading them in another order would bend every limb wrongly."""
    zxy = _chain(("Zrotation", "Xrotation", "Yrotation"))
    pos = forward_kinematics(zxy, np.array([[90.0, 90.0, 0.0, 0.0]]))
    # Rz(90) Rx(90) (0,0,1) = Rz(90) (0,-1,0) = (1,0,0)
    np.testing.assert_allclose(pos[0, 1], [1, 0, 0], atol=1e-12)
    xzy = _chain(("Xrotation", "Zrotation", "Yrotation"))
    pos = forward_kinematics(xzy, np.array([[90.0, 90.0, 0.0, 0.0]]))
    # Rx(90) Rz(90) (0,0,1) = Rx(90) (0,0,1) = (0,-1,0)
    np.testing.assert_allclose(pos[0, 1], [0, -1, 0], atol=1e-12)


def test_fk_composes_child_rotations_and_position_channels() -> None:
    """A child's rotation turns its own subtree only, and root position channels move everything."""
    sk = BvhSkeleton(names=("a", "b", "b_end"), parents=(-1, 0, 1),
                     offsets=np.array([[9.0, 9, 9], [0, 0, 1], [0, 0, 1]]),
                     channels=(("Xposition", "Yposition", "Zposition"), ("Yrotation",), ()))
    pos = forward_kinematics(sk, np.array([[1.0, 2.0, 3.0, 90.0]]))
    np.testing.assert_allclose(pos[0], [[1, 2, 3], [1, 2, 4], [2, 2, 4]], atol=1e-12)


# --- flavours and the canonical frame ------------------------------------------------------------


def test_raw_cmu_names_load_in_metres(tmp_path: Path) -> None:
    """Raw CMU joint names map through the table, with CMU units scaled to metres."""
    motion = load_bvh(write(tmp_path, bvh_text(walk_frames())))
    assert motion.source["flavour"] == "cmu" and motion.joints_w.shape == (60, 22, 3)
    thigh = np.linalg.norm(motion.joints_w[:, J["left_hip"]] - motion.joints_w[:, J["left_knee"]], axis=1)
    np.testing.assert_allclose(thigh, 0.42, atol=1e-5)
    assert motion.joints_w[0, J["pelvis"], 2] == pytest.approx(HIP_HEIGHT_M, abs=1e-5)


@pytest.mark.parametrize("flavour", ["motionbuilder", "daz"])
def test_every_flavour_gives_the_same_canonical_joints(tmp_path: Path, flavour: str) -> None:
    """The same capture named in another convention must give identical canonical motion."""
    frames = walk_frames()
    reference = load_bvh(write(tmp_path, bvh_text(frames), "cmu.bvh")).joints_w
    other_frames = np.concatenate([frames[:1] * 0, frames]) if flavour == "daz" else frames
    motion = load_bvh(write(tmp_path, bvh_text(other_frames, flavour), f"{flavour}.bvh"))
    assert motion.source["flavour"] == flavour
    np.testing.assert_allclose(motion.joints_w, reference, atol=1e-5)


def test_daz_t_pose_frame_is_dropped_unless_asked_to_keep(tmp_path: Path) -> None:
    """The Daz conversion's added frame 0 is not motion; keeping it would start every clip in a T-pose."""
    path = write(tmp_path, bvh_text(walk_frames(40), "daz"))
    assert load_bvh(path).num_frames == 39
    assert load_bvh(path, tpose_frame=False).num_frames == 40


def test_heading_is_aligned_to_face_plus_x(tmp_path: Path) -> None:
    """Whatever way the person faces in the file, the canonical clip starts facing +x, left +y."""
    motion = load_bvh(write(tmp_path, bvh_text(walk_frames(yaw_deg=130.0))))
    first = motion.joints_w[0]
    across = first[J["left_hip"]] - first[J["right_hip"]]
    assert across[1] > 0.15 and abs(across[0]) < 1e-6
    travel = motion.joints_w[-1, J["pelvis"]] - first[J["pelvis"]]
    assert travel[0] == pytest.approx(59 / 60, abs=1e-4) and abs(travel[1]) < 1e-6
    np.testing.assert_allclose(first[J["pelvis"], :2], 0.0, atol=1e-9)


def test_feet_are_put_on_the_floor(tmp_path: Path) -> None:
    """A capture whose origin is not at the floor still stands on z = 0 (lowest foot joint)."""
    motion = load_bvh(write(tmp_path, bvh_text(walk_frames(lift_m=0.3))))
    feet = motion.joints_w[:, [J["left_ankle"], J["right_ankle"], J["left_foot"], J["right_foot"]], 2]
    assert feet.min() == pytest.approx(0.0, abs=1e-9)
    assert motion.joints_w[0, J["pelvis"], 2] == pytest.approx(HIP_HEIGHT_M, abs=1e-5)


def test_spine_and_collars_are_derived_along_the_chain(tmp_path: Path) -> None:
    """spine1..3 lie on the pelvis-neck chain at fixed fractions; collars sit between neck and shoulder."""
    j = load_bvh(write(tmp_path, bvh_text(walk_frames(5))), tpose_frame=False).joints_w[0]
    height = j[J["neck"], 2] - j[J["pelvis"], 2]
    for name, frac in zip(("spine1", "spine2", "spine3"), SPINE_FRACTIONS):
        assert j[J[name], 2] - j[J["pelvis"], 2] == pytest.approx(frac * height, abs=1e-6)
    for side in ("left", "right"):
        lateral = abs(j[J[f"{side}_collar"], 1])
        assert 0.02 < lateral < abs(j[J[f"{side}_shoulder"], 1])


def test_frame_rate_can_be_overridden(tmp_path: Path) -> None:
    """Headers can state the wrong rate (141_16 says 120 fps, was 60); the override sets time."""
    path = write(tmp_path, bvh_text(walk_frames(61), fps=120.0))
    assert load_bvh(path).fps == 120.0
    motion = load_bvh(path, fps=60.0)
    assert motion.fps == 60.0 and motion.duration_s == pytest.approx(1.0)


def test_leading_held_frames_and_teleports_are_dropped(tmp_path: Path) -> None:
    """Filled-in held poses and a pelvis teleport at the start are capture artefacts, not motion."""
    frames = walk_frames()
    frames[1:4] = frames[0]
    frames[4, 0] += 2.0
    motion = load_bvh(write(tmp_path, bvh_text(frames)))
    assert motion.source["first_frame"] == 5 and motion.num_frames == 55


def test_pelvis_teleport_mid_clip_names_the_line(tmp_path: Path) -> None:
    """A jump no human makes inside the clip is corrupt data and must name the line."""
    frames = walk_frames()
    frames[30:, 0] += 1.0
    text = bvh_text(frames)
    with pytest.raises(LwbcError, match=rf"clip\.bvh:{data_line(text, 30)}: the pelvis jumps"):
        load_bvh(write(tmp_path, text))


# --- bad input ------------------------------------------------------------------------------------


def test_fewer_frames_than_declared_is_an_error(tmp_path: Path) -> None:
    """A truncated file must not load as a shorter clip."""
    path = write(tmp_path, bvh_text(walk_frames(20), declared=25))
    with pytest.raises(LwbcError, match=r"clip\.bvh:\d+: header declares 25 frames but the file holds 20"):
        load_bvh(path)


def test_file_cut_mid_line_names_the_line(tmp_path: Path) -> None:
    """A download cut in the middle of a motion line is reported with the line."""
    text = bvh_text(walk_frames(20))
    path = write(tmp_path, text[:-200])
    with pytest.raises(LwbcError, match=rf"clip\.bvh:{data_line(text, 19)}: .*cut mid-line"):
        load_bvh(path)


def test_file_cut_in_the_header_is_an_error(tmp_path: Path) -> None:
    """A file that ends inside the hierarchy says so instead of crashing."""
    text = bvh_text(walk_frames(5))
    with pytest.raises(LwbcError, match=r"clip\.bvh:\d+: no MOTION section"):
        load_bvh(write(tmp_path, text[: text.index("MOTION") // 2]))


def test_wrong_channel_count_on_a_motion_line(tmp_path: Path) -> None:
    """A line with a missing value would shift every channel after it."""
    text = bvh_text(walk_frames(20))
    lines = text.splitlines()
    bad = data_line(text, 7)
    lines[bad - 1] = " ".join(lines[bad - 1].split()[:-1])
    with pytest.raises(LwbcError, match=rf"clip\.bvh:{bad}: motion line has 77 values, expected 78"):
        load_bvh(write(tmp_path, "\n".join(lines)))


@pytest.mark.parametrize("value, message", [("abc", "non-numeric motion value 'abc'"),
                                            ("nan", "motion line holds NaN or infinite")])
def test_bad_values_name_the_line(tmp_path: Path, value: str, message: str) -> None:
    """Non-numeric and NaN channel values are reported with their line."""
    text = bvh_text(walk_frames(20))
    lines = text.splitlines()
    bad = data_line(text, 11)
    row = lines[bad - 1].split()
    row[9] = value
    lines[bad - 1] = " ".join(row)
    with pytest.raises(LwbcError, match=rf"clip\.bvh:{bad}: {message}"):
        load_bvh(write(tmp_path, "\n".join(lines)))


def test_unknown_joint_names_are_listed(tmp_path: Path) -> None:
    """An unsupported naming must list what is missing and which names were not understood."""
    text = bvh_text(walk_frames(5)).replace("JOINT ltibia", "JOINT lshinbone")
    with pytest.raises(LwbcError) as info:
        load_bvh(write(tmp_path, text))
    message = str(info.value)
    assert "clip.bvh" in message and "left_knee: ltibia" in message and "lshinbone" in message
    assert "daz, motionbuilder, cmu" in message


def test_wrong_unit_scale_is_caught(tmp_path: Path) -> None:
    """A unit mix-up (centimetres read as CMU units) would make a 5 m giant; it must be refused."""
    with pytest.raises(LwbcError, match=r"clip\.bvh: at scale_m=1.0: leg length .* is not human"):
        load_bvh(write(tmp_path, bvh_text(walk_frames(5))), scale_m=1.0)


# --- folders and manifests ------------------------------------------------------------------------


def test_folder_keeps_loading_past_a_bad_file(tmp_path: Path) -> None:
    """One broken file becomes a failure entry; the other clips still load."""
    write(tmp_path, bvh_text(walk_frames(10)), "a.bvh")
    write(tmp_path, bvh_text(walk_frames(10), declared=12), "b.bvh")
    write(tmp_path, bvh_text(walk_frames(10)), "c.bvh")
    result = load_bvh_folder(tmp_path)
    assert result.names == ("a", "c")
    assert len(result.failures) == 1 and result.failures[0][0].endswith("b.bvh")
    assert "declares 12 frames" in result.failures[0][1]


def test_manifest_supplies_captions_difficulty_and_true_fps(tmp_path: Path) -> None:
    """Manifest entries set captions, difficulty and the true frame rate of each clip."""
    (tmp_path / "bvh").mkdir()
    write(tmp_path / "bvh", bvh_text(walk_frames(61), fps=120.0), "x.bvh")
    entry = {"file": "bvh/x.bvh", "cmu_trial": "99_01", "captions": ["a person walks"], "difficulty": "hard",
             "true_fps": 60}
    (tmp_path / "manifest.json").write_text(json.dumps([entry]))
    result = load_bvh_folder(tmp_path)
    assert result.failures == ()
    (motion,) = result.motions
    assert (motion.name, motion.captions, motion.difficulty, motion.fps) == ("99_01", ("a person walks",), "hard", 60.0)
    assert motion.source["cmu_trial"] == "99_01" and motion.source["header_fps"] == 120.0


def test_manifest_sha256_mismatch_is_a_failure(tmp_path: Path) -> None:
    """A clip that is not the one the manifest describes must not be used silently."""
    write(tmp_path, bvh_text(walk_frames(10)), "x.bvh")
    (tmp_path / "manifest.json").write_text(json.dumps([{"file": "x.bvh", "sha256": "0" * 64}]))
    result = load_bvh_folder(tmp_path)
    assert result.motions == () and "does not match the manifest" in result.failures[0][1]


def test_manifest_with_unknown_key_is_refused(tmp_path: Path) -> None:
    """A misspelt manifest key names the key and the valid ones."""
    (tmp_path / "m.json").write_text(json.dumps([{"file": "x.bvh", "caption": ["typo"]}]))
    with pytest.raises(LwbcError, match=r"m\.json: entry 0: unknown key 'caption'; valid: file, name"):
        read_manifest(tmp_path / "m.json")


def test_large_file_parses_fast(tmp_path: Path) -> None:
    """A 450 kB clip must load in well under a second (the motion block is parsed with numpy)."""
    path = write(tmp_path, bvh_text(walk_frames(700)))
    assert path.stat().st_size > 450_000
    start = time.perf_counter()
    load_bvh(path)
    assert time.perf_counter() - start < 0.5


# --- the real CMU clips ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def cmu(cmu_dir: Path) -> dict:
    """Every manifest clip loaded once, with the manifest entries by name."""
    result = load_bvh_folder(cmu_dir)
    entries = {e.name: e for e in read_manifest(cmu_dir / "manifest.json")}
    return {"result": result, "entries": entries, "motions": {m.name: m for m in result.motions}}


def test_cmu_every_manifest_clip_loads(cmu: dict) -> None:
    """All 13 real clips, in both naming flavours present, load without a failure."""
    assert cmu["result"].failures == ()
    assert set(cmu["motions"]) == set(cmu["entries"])
    assert {m.source["flavour"] for m in cmu["motions"].values()} == {"daz", "motionbuilder"}
    for name, motion in cmu["motions"].items():
        assert motion.captions == cmu["entries"][name].captions
        assert motion.difficulty == cmu["entries"][name].difficulty


def test_cmu_bone_lengths_are_human(cmu: dict) -> None:
    """Thigh and shin lengths and standing pelvis height show the unit scale and mapping are right."""
    assert len(cmu["motions"]) == 13
    for name, motion in cmu["motions"].items():
        j = motion.joints_w
        for side in ("left", "right"):
            thigh = np.linalg.norm(j[:, J[f"{side}_hip"]] - j[:, J[f"{side}_knee"]], axis=1)
            shin = np.linalg.norm(j[:, J[f"{side}_knee"]] - j[:, J[f"{side}_ankle"]], axis=1)
            assert np.all((thigh > 0.35) & (thigh < 0.5)), name
            assert np.all((shin > 0.35) & (shin < 0.5)), name
        assert np.all(j[:, J["head"], 2] > j[:, J["pelvis"], 2] + 0.3), name
        if motion.difficulty == "easy":  # quasi-static or slow: the legs straighten when standing
            standing_m = np.percentile(j[:, J["pelvis"], 2], 90)
            assert 0.8 < standing_m < 1.1, (name, standing_m)


def test_cmu_clips_start_facing_plus_x_on_the_floor(cmu: dict) -> None:
    """Every clip starts with its left along +y and its feet on the floor."""
    for name, motion in cmu["motions"].items():
        first = motion.joints_w[0]
        assert first[J["left_hip"], 1] > first[J["right_hip"], 1] + 0.1, name
        feet = motion.joints_w[:, [J["left_ankle"], J["right_ankle"], J["left_foot"], J["right_foot"]], 2]
        window = int(motion.fps)
        assert feet[:window].min() == pytest.approx(0.0, abs=1e-9) and feet.min() > -0.05, name


def test_cmu_walks_travel_forward(cmu: dict) -> None:
    """Walking and running clips move along +x after heading alignment, at human speeds."""
    walks = [n for n, e in cmu["entries"].items() if e.provenance["cmu_description"] in ("walk", "slow walk", "run")]
    assert len(walks) >= 5
    for name in walks:
        pelvis = cmu["motions"][name].joints_w[:, J["pelvis"]]
        travel = pelvis[-1] - pelvis[0]
        speed = np.linalg.norm(travel[:2]) / cmu["motions"][name].duration_s
        assert travel[0] > 1.0 and abs(travel[1]) < 0.3 * travel[0], name
        assert 0.5 < speed < 5.0, name


def test_cmu_141_16_at_true_fps_has_human_speeds(cmu: dict, cmu_dir: Path) -> None:
    """At the manifest's 60 fps the wave is a 5 s clip with hand and pelvis speeds a person makes;
    the header's 120 fps would double every speed."""
    motion = cmu["motions"]["141_16"]
    assert motion.fps == 60.0 and motion.duration_s == pytest.approx(298 / 60)
    pelvis = motion.joints_w[:, J["pelvis"], :2]
    mean_pelvis = np.linalg.norm(np.diff(pelvis, axis=0), axis=1).mean() * motion.fps
    wrist = motion.joints_w[:, J["right_wrist"]]
    peak_wrist = np.linalg.norm(np.diff(wrist, axis=0), axis=1).max() * motion.fps
    assert mean_pelvis < 0.3 and 0.5 < peak_wrist < 4.0
    header = load_bvh(cmu_dir / "bvh" / "141_16.bvh")
    assert header.fps == 120.0


def test_cmu_real_file_parses_fast(cmu_dir: Path) -> None:
    """The 450 kB 02_01 clip loads in well under a second (344 file frames less its T-pose frame
    and the 3 frames of its blend-in from the T-pose)."""
    path = cmu_dir / "bvh" / "02_01.bvh"
    start = time.perf_counter()
    parse_bvh(path)
    motion = load_bvh(path)
    assert time.perf_counter() - start < 0.5 and motion.num_frames == 340
    assert motion.source["blend_in_frames"] == 3 and motion.source["first_frame"] == 4


def test_blend_in_from_a_reference_pose_is_detected() -> None:
    """Three leading frames whose arm swings 0.5 rad per frame into a slowly moving clip are a
    blend-in; a clip that moves the same throughout has none."""
    from lwbc.motion.builtin import builtin_motions
    from lwbc.motion.sources import leading_blend_frames
    from lwbc.motion.skeleton import JOINT_INDEX

    clip = builtin_motions(120.0)[13].joints_w  # waving: the arm moves, slowly
    assert leading_blend_frames(clip, 120.0) == 0
    blended = clip.copy()
    wrist, elbow = JOINT_INDEX["right_wrist"], JOINT_INDEX["right_elbow"]
    for k, angle in enumerate((1.5, 1.0, 0.5)):
        c, s = np.cos(angle), np.sin(angle)
        arm = blended[k, wrist] - blended[k, elbow]
        blended[k, wrist] = blended[k, elbow] + np.array([c * arm[0] - s * arm[2], arm[1], s * arm[0] + c * arm[2]])
    assert leading_blend_frames(blended, 120.0) == 3


def test_difficulty_is_inferred_without_a_manifest(cmu_dir: Path) -> None:
    """A BVH clip loaded without a manifest is labelled by its speed, as HumanML3D clips are:
    a run is hard, a wave easy (not everything easy)."""
    run = load_bvh(cmu_dir / "bvh" / "09_01.bvh")
    wave = load_bvh(cmu_dir / "bvh" / "141_16.bvh", fps=60.0)
    assert run.difficulty == "hard" and wave.difficulty == "easy"
    assert run.source["difficulty_inferred"]
    assert load_bvh(cmu_dir / "bvh" / "09_01.bvh", difficulty="easy").difficulty == "easy"
