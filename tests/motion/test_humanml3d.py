"""HumanML3D loader: axes, captions and sub-clips, difficulty, and each kind of bad input."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from lwbc.errors import LwbcError
from lwbc.motion.humanml3d import HUMANML3D_FPS, load_humanml3d
from lwbc.motion.skeleton import JOINT_INDEX as J
from lwbc.motion.sources import infer_difficulty

# Rest pose in HumanML3D's frame: Y up, facing +Z, left along +X (metres, pelvis over the origin).
_REST_H = {
    "pelvis": (0, 0.95, 0), "left_hip": (0.09, 0.86, 0), "right_hip": (-0.09, 0.86, 0), "spine1": (0, 1.07, 0),
    "left_knee": (0.1, 0.48, 0), "right_knee": (-0.1, 0.48, 0), "spine2": (0, 1.2, 0),
    "left_ankle": (0.1, 0.08, 0), "right_ankle": (-0.1, 0.08, 0), "spine3": (0, 1.26, 0),
    "left_foot": (0.1, 0.02, 0.12), "right_foot": (-0.1, 0.02, 0.12), "neck": (0, 1.48, 0),
    "left_collar": (0.07, 1.4, 0), "right_collar": (-0.07, 1.4, 0), "head": (0, 1.56, 0.03),
    "left_shoulder": (0.17, 1.42, 0), "right_shoulder": (-0.17, 1.42, 0), "left_elbow": (0.2, 1.15, 0),
    "right_elbow": (-0.2, 1.15, 0), "left_wrist": (0.22, 0.9, 0.05), "right_wrist": (-0.22, 0.9, 0.05),
}
REST_H = np.array([_REST_H[n] for n in sorted(_REST_H, key=J.__getitem__)], dtype=np.float32)


def clip_h(num_frames: int = 60, speed_m_per_s: float = 0.0, bob_m: float = 0.0) -> np.ndarray:
    """A (T, 22, 3) HumanML3D-frame clip moving forward (+Z) at a speed, optionally bobbing up and down."""
    t = np.arange(num_frames) / HUMANML3D_FPS
    shift = np.zeros((num_frames, 1, 3), dtype=np.float32)
    shift[:, 0, 2] = speed_m_per_s * t
    shift[:, 0, 1] = bob_m * 0.5 * (1 - np.cos(2 * np.pi * t))
    return REST_H[None] + shift


def write_clip(root: Path, clip_id: str, joints: np.ndarray | None, captions: list[str] | None) -> None:
    """Write new_joints/<id>.npy and texts/<id>.txt exactly as HumanML3D lays them out."""
    (root / "new_joints").mkdir(parents=True, exist_ok=True)
    (root / "texts").mkdir(parents=True, exist_ok=True)
    if joints is not None:
        np.save(root / "new_joints" / f"{clip_id}.npy", joints)
    if captions is not None:
        (root / "texts" / f"{clip_id}.txt").write_text("\n".join(captions) + "\n")


def line(caption: str, start: str = "0.0", end: str = "0.0") -> str:
    tokens = " ".join(f"{w}/NOUN" for w in caption.split())
    return f"{caption}#{tokens}#{start}#{end}"


def test_axes_become_z_up_facing_plus_x(tmp_path: Path) -> None:
    """HumanML3D's Y-up, +Z-facing clips must arrive facing +x with the left along +y, Z up."""
    write_clip(tmp_path, "000001", clip_h(speed_m_per_s=1.0), [line("a person walks forward")])
    (motion,) = load_humanml3d(tmp_path).motions
    first = motion.joints_w[0]
    np.testing.assert_allclose(first[J["left_hip"]], [0, 0.09, 0.86], atol=1e-6)
    assert first[J["head"], 2] > first[J["pelvis"], 2] and first[J["left_foot"], 0] > first[J["left_ankle"], 0]
    travel = motion.joints_w[-1, J["pelvis"]] - first[J["pelvis"]]
    np.testing.assert_allclose(travel, [59 / 20, 0, 0], atol=1e-5)
    assert motion.fps == 20.0 and motion.source["loader"] == "humanml3d"


def test_whole_clip_captions_are_gathered(tmp_path: Path) -> None:
    """Every 0#0 line (0, 0.0 or NaN) is a caption of the whole clip."""
    write_clip(tmp_path, "000002", clip_h(), [line("a person stands"), line("someone waits", "0", "0"),
                                               line("a man is idle", "nan", "nan")])
    (motion,) = load_humanml3d(tmp_path).motions
    assert motion.name == "000002" and motion.num_frames == 60
    assert motion.captions == ("a person stands", "someone waits", "a man is idle")


def test_ranged_lines_become_sub_clips(tmp_path: Path) -> None:
    """A line with a time range is its own clip <id>_<k>, cut to that range at 20 fps."""
    joints = clip_h(speed_m_per_s=0.5)
    write_clip(tmp_path, "000003", joints, [line("a person walks"), line("a person starts walking", "0.5", "1.5"),
                                             line("a person keeps walking", "2.0", "2.9")])
    motions = {m.name: m for m in load_humanml3d(tmp_path).motions}
    assert set(motions) == {"000003", "000003_0", "000003_1"}
    sub = motions["000003_0"]
    assert sub.captions == ("a person starts walking",) and sub.source["frame_range"] == [10, 30]
    np.testing.assert_allclose(sub.joints_w, motions["000003"].joints_w[10:30])
    assert motions["000003_1"].num_frames == 18


def test_clip_with_only_ranged_lines_skips_the_whole_clip(tmp_path: Path) -> None:
    """As in HumanML3D, an uncaptioned whole clip is not a training sample."""
    write_clip(tmp_path, "000004", clip_h(), [line("a person raises a hand", "0.5", "1.0")])
    assert load_humanml3d(tmp_path).names == ("000004_0",)


def test_difficulty_map_is_used_and_sub_clips_inherit_it(tmp_path: Path) -> None:
    """The mapping file labels clips; a sub-clip without its own entry takes its clip's label."""
    write_clip(tmp_path, "000005", clip_h(), [line("a person stands"), line("a person shifts", "0.5", "1.5")])
    (tmp_path / "difficulty.json").write_text(json.dumps({"000005": "hard"}))
    result = load_humanml3d(tmp_path, difficulty_map=tmp_path / "difficulty.json")
    assert [m.difficulty for m in result.motions] == ["hard", "hard"]
    assert result.motions[0].source["difficulty_from"] == "map"


def test_difficulty_is_inferred_from_speed_without_a_map(tmp_path: Path) -> None:
    """Without labels, running and large vertical motion are hard, standing is easy."""
    write_clip(tmp_path, "stand", clip_h(), [line("a person stands")])
    write_clip(tmp_path, "run", clip_h(speed_m_per_s=2.5), [line("a person runs")])
    write_clip(tmp_path, "jump", clip_h(bob_m=0.4), [line("a person jumps")])
    labels = {m.name: m.difficulty for m in load_humanml3d(tmp_path).motions}
    assert labels == {"stand": "easy", "run": "hard", "jump": "hard"}


def test_infer_difficulty_thresholds() -> None:
    """The documented rule: mean pelvis speed 1.2 m/s and pelvis height range 0.25 m split the levels."""
    slow = clip_h(speed_m_per_s=1.1)[..., [2, 0, 1]]
    fast = clip_h(speed_m_per_s=1.3)[..., [2, 0, 1]]
    low = clip_h(bob_m=0.2)[..., [2, 0, 1]]
    high = clip_h(bob_m=0.3)[..., [2, 0, 1]]
    assert [infer_difficulty(c, 20.0) for c in (slow, fast, low, high)] == ["easy", "hard", "easy", "hard"]


def test_bad_difficulty_map_value_is_refused(tmp_path: Path) -> None:
    """A typo in the mapping names the file, the clip and the valid levels."""
    write_clip(tmp_path, "000006", clip_h(), [line("a person stands")])
    (tmp_path / "d.json").write_text(json.dumps({"000006": "medium"}))
    with pytest.raises(LwbcError, match=r"d\.json: clip '000006': unknown difficulty 'medium'; valid: easy, hard"):
        load_humanml3d(tmp_path, difficulty_map=tmp_path / "d.json")


def test_empty_folder_is_an_error(tmp_path: Path) -> None:
    """Pointing at the wrong folder must say what a HumanML3D folder holds."""
    with pytest.raises(LwbcError, match=r"empty HumanML3D folder; expected new_joints/<id>\.npy"):
        load_humanml3d(tmp_path)


def test_caption_file_without_motion_is_a_failure(tmp_path: Path) -> None:
    """A caption file without its motion is reported; the other clips still load."""
    write_clip(tmp_path, "000007", clip_h(), [line("a person stands")])
    write_clip(tmp_path, "000008", None, [line("a person waves")])
    result = load_humanml3d(tmp_path)
    assert result.names == ("000007",)
    (file, message), = result.failures
    assert file.endswith("000008.txt") and "caption file without its motion new_joints/000008.npy" in message


def test_motion_with_wrong_shape_is_a_failure(tmp_path: Path) -> None:
    """A (T, 24, 3) array (SMPL with hands) must not be read as the 22 canonical joints."""
    write_clip(tmp_path, "000009", np.zeros((30, 24, 3), np.float32), [line("a person stands")])
    write_clip(tmp_path, "000010", clip_h(), [line("a person stands")])
    result = load_humanml3d(tmp_path)
    assert result.names == ("000010",)
    (file, message), = result.failures
    assert file.endswith("000009.npy") and "shape (30, 24, 3), expected (T, 22, 3)" in message


def test_motion_with_nan_is_a_failure(tmp_path: Path) -> None:
    """NaN joints would poison retargeting; the file and frame are named."""
    joints = clip_h()
    joints[12, 3, 1] = np.nan
    write_clip(tmp_path, "000011", joints, [line("a person stands")])
    (file, message), = load_humanml3d(tmp_path).failures
    assert "000011.npy" in message and "NaN or infinite values (first at frame 12)" in message


def test_malformed_caption_line_names_file_and_line(tmp_path: Path) -> None:
    """A caption line without its four '#' fields is reported with its line number."""
    write_clip(tmp_path, "000012", clip_h(), [line("a person stands"), "a person sits down#0.0#0.0"])
    (file, message), = load_humanml3d(tmp_path).failures
    assert "000012.txt:2: expected 'caption#tokens#start#end' (4 fields), got 3" in message


def test_non_numeric_range_names_the_line(tmp_path: Path) -> None:
    """A range that is not a number of seconds names the file and line."""
    write_clip(tmp_path, "000013", clip_h(), [line("a person stands", "zero", "1.0")])
    (file, message), = load_humanml3d(tmp_path).failures
    assert "000013.txt:1: start time must be a number of seconds, got 'zero'" in message


def test_range_outside_the_clip_fails_only_that_line(tmp_path: Path) -> None:
    """A range past the end of the clip is reported; the clip's other captions survive."""
    write_clip(tmp_path, "000014", clip_h(40), [line("a person stands"), line("a person turns", "5.0", "6.0")])
    result = load_humanml3d(tmp_path)
    assert result.names == ("000014",)
    (file, message), = result.failures
    assert file.endswith("000014.txt:2") and "leaves 0 frame(s) of the 40-frame clip" in message


def test_humanml3d_library_carries_the_feasibility_check(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """`motion build --source humanml3d` checks every clip and `motion check` reads the library:
    a person standing still is feasible; one whose whole body is jerked back and forth (10 cm at
    2 Hz, feet never lifted) is not: no floor force under the feet can do that."""
    from lwbc import cli
    from lwbc.motion.library import load_motion_library

    write_clip(tmp_path, "000001", clip_h(80), [line("a person stands still")])
    jerked = clip_h(80)
    jerked[:, :, 2] += (0.1 * np.sin(2 * np.pi * 2.0 * np.arange(80) / HUMANML3D_FPS))[:, None]
    write_clip(tmp_path, "000002", jerked, [line("a person is jerked back and forth")])
    out = tmp_path / "lib.npz"
    assert cli.main(["motion", "build", "--source", "humanml3d", str(tmp_path), "--out", str(out), "--json"]) == 0
    capsys.readouterr()
    lib = load_motion_library(out)
    assert lib.clip("000001").check["feasible"] and not lib.clip("000002").check["feasible"]
    assert cli.main(["motion", "check", str(out), "--json"]) == 0
    report = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert report["num_clips"] == 2 and report["infeasible"] == ["000002"]
