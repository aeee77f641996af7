"""`lwbc motion build` / `lwbc motion info`: a small library end to end, and failure handling."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from lwbc import cli
from lwbc.motion import build
from lwbc.motion.builtin import builtin_motions
from lwbc.motion.library import load_motion_library
from lwbc.motion.skeleton import HumanMotion
from lwbc.robot.joints import JOINT_NAMES_27, JOINT_NAMES_29, KEYPOINT_NAMES


@pytest.fixture(scope="module")
def short_motions() -> list[HumanMotion]:
    """Two built-in clips cut to 1.2 s, enough to exercise every stage quickly."""
    import dataclasses

    chosen = [m for m in builtin_motions() if m.name in ("stand_still", "wave_right_hand")]
    return [dataclasses.replace(m, joints_w=m.joints_w[:60]) for m in chosen]


def last_json(out: str) -> dict:
    return json.loads(out.strip().splitlines()[-1])


def test_build_writes_a_loadable_library(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """The builtin source with --clips must write a 50 fps, 27-DoF library holding those clips."""
    out = tmp_path / "lib.npz"
    rc = cli.main(["motion", "build", "--source", "builtin", "--clips", "stand_still,jump_in_place",
                   "--out", str(out), "--json"])
    summary = last_json(capsys.readouterr().out)
    assert rc == 0 and summary["num_clips"] == 2 and summary["failures"] == []
    assert summary["joint_limit_violations"] == 0 and summary["mean_keypoint_err_m"] < 0.03
    lib = load_motion_library(out)
    assert lib.names == ("stand_still", "jump_in_place") and lib.fps == 50.0
    assert lib.joint_names == JOINT_NAMES_27 and lib.keypoint_names == KEYPOINT_NAMES
    jump = lib.clip("jump_in_place")
    assert np.allclose(np.linalg.norm(jump.root_quat_wxyz, axis=1), 1.0, atol=1e-6)
    assert np.allclose(jump.joint_vel, np.gradient(jump.joint_pos, 1 / 50.0, axis=0), atol=1e-3)
    assert jump.captions and jump.stats["num_frames"] == jump.num_frames
    assert lib.build_config["source"] == "builtin" and "retarget" in lib.build_config


def test_keypoints_in_base_frame_match_world(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                             short_motions: list[HumanMotion]) -> None:
    """Base-frame keypoints must be the world keypoints seen from the pelvis (what observations use)."""
    from scipy.spatial.transform import Rotation

    monkeypatch.setattr(build, "load_source", lambda *a, **k: (short_motions[1:], []))
    assert cli.main(["motion", "build", "--source", "builtin", "--out", str(tmp_path / "l.npz")]) == 0
    clip = load_motion_library(tmp_path / "l.npz").clips[0]
    rot = Rotation.from_quat(clip.root_quat_wxyz, scalar_first=True)
    back_w = np.stack([rot.apply(clip.keypoint_pos_b[:, k]) for k in range(7)], 1) + clip.root_pos_w[:, None]
    assert np.allclose(back_w, clip.keypoint_pos_w, atol=1e-5)


def test_info_prints_the_clip_table(tmp_path: Path, capsys: pytest.CaptureFixture,
                                    monkeypatch: pytest.MonkeyPatch, short_motions: list[HumanMotion]) -> None:
    """`motion info` must list each clip with its duration, difficulty, error and captions."""
    monkeypatch.setattr(build, "load_source", lambda *a, **k: (short_motions, []))
    out = tmp_path / "lib.npz"
    assert cli.main(["motion", "build", "--source", "builtin", "--out", str(out)]) == 0
    capsys.readouterr()
    assert cli.main(["motion", "info", str(out)]) == 0
    text = capsys.readouterr().out
    for word in ("clip", "duration_s", "difficulty", "mean_keypoint_err_cm", "captions", "stand_still",
                 "wave_right_hand"):
        assert word in text
    assert cli.main(["motion", "info", str(out), "--json"]) == 0
    info = last_json(capsys.readouterr().out)
    assert [c["name"] for c in info["clips"]] == ["stand_still", "wave_right_hand"]
    assert info["clips"][0]["duration_s"] == pytest.approx(59 / 50)


def broken_motion() -> HumanMotion:
    """A clip whose skeleton collapsed to a point (retargeting cannot scale it)."""
    joints = 1e-3 * np.random.default_rng(0).normal(size=(30, 22, 3))
    return HumanMotion(name="collapsed", joints_w=joints, fps=50.0, captions=("nothing",), difficulty="easy")


def test_failing_clip_is_skipped_and_reported(tmp_path: Path, capsys: pytest.CaptureFixture,
                                              monkeypatch: pytest.MonkeyPatch,
                                              short_motions: list[HumanMotion]) -> None:
    """One bad clip must be named on stderr and in the JSON while the others are still written."""
    monkeypatch.setattr(build, "load_source", lambda *a, **k: ([broken_motion(), *short_motions], []))
    out = tmp_path / "lib.npz"
    rc = cli.main(["motion", "build", "--source", "builtin", "--out", str(out), "--json"])
    captured = capsys.readouterr()
    assert rc == 0
    lines = captured.err.splitlines()
    # one plain progress line per clip (no progress-bar carriage returns), the failure said once
    assert "\r" not in captured.err and [line.split(":")[0] for line in lines[:3]] == [
        "retarget 1/3 collapsed", "retarget 2/3 stand_still", "retarget 3/3 wave_right_hand"]
    assert lines[0].startswith("retarget 1/3 collapsed: skipped (retarget failed): ")
    assert sum("collapsed" in line for line in lines) == 1
    summary = last_json(captured.out)
    assert [f["clip"] for f in summary["failures"]] == ["collapsed"]
    assert load_motion_library(out).names == ("stand_still", "wave_right_hand")


def test_loader_failures_are_reported_and_the_rest_written(tmp_path: Path, capsys: pytest.CaptureFixture,
                                                           cmu_dir: Path) -> None:
    """A BVH file that does not parse must be reported by name; the good file still becomes a clip."""
    folder = tmp_path / "bvh"
    folder.mkdir()
    shutil.copy(cmu_dir / "bvh" / "141_16.bvh", folder / "wave.bvh")
    (folder / "garbage.bvh").write_text("HIERARCHY\nthis is not a skeleton\n")
    out = tmp_path / "lib.npz"
    rc = cli.main(["motion", "build", "--source", "bvh", str(folder), "--fps", "60", "--out", str(out), "--json"])
    captured = capsys.readouterr()
    assert rc == 0 and "garbage.bvh" in captured.err
    assert [f["stage"] for f in last_json(captured.out)["failures"]] == ["load"]
    assert load_motion_library(out).names == ("wave",)


def test_nothing_written_when_every_clip_fails(tmp_path: Path, capsys: pytest.CaptureFixture,
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    """With no usable clip the command must fail with one message and leave no file behind."""
    monkeypatch.setattr(build, "load_source", lambda *a, **k: ([broken_motion()], []))
    out = tmp_path / "lib.npz"
    assert cli.main(["motion", "build", "--source", "builtin", "--out", str(out)]) == 2
    lines = capsys.readouterr().err.splitlines()
    # the clip's progress line gives the reason; the error line does not repeat it
    assert len(lines) == 2 and lines[0].startswith("retarget 1/1 collapsed: skipped (retarget failed): ")
    assert lines[1] == "lwbc: error: no clip could be retargeted (1 tried, each reason above); nothing written"
    assert not out.exists()


def test_a_folder_where_nothing_loads_is_one_error_line(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """No progress stub, no separate 'skipped' lines: one line naming each file's reason once."""
    folder = tmp_path / "bvh"
    folder.mkdir()
    (folder / "a.bvh").write_text("HIERARCHY\nROOT Hips\n")
    (folder / "b.bvh").write_text("garbage\n")
    assert cli.main(["motion", "build", "--source", "bvh", str(folder), "--out", str(tmp_path / "x.npz")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"lwbc: error: nothing to build from {folder}: no file loaded (")
    assert err.count("a.bvh") == 1 and err.count("b.bvh") == 1 and not (tmp_path / "x.npz").exists()


@pytest.mark.parametrize("argv, message", [
    (["--source", "builtin", "--clips", "moonwalk"], "unknown clip 'moonwalk'; valid:"),
    (["--source", "bvh"], "--source bvh needs a folder"),
    (["--source", "builtin", "--manifest", "m.json"], "--manifest and --fps apply to --source bvh only"),
    (["--source", "builtin", "--max-clips", "0"], "--max-clips must be at least 1"),
])
def test_bad_arguments_are_one_line_errors(tmp_path: Path, capsys: pytest.CaptureFixture,
                                           argv: list[str], message: str) -> None:
    """Wrong options must exit 2 with a message that says what is valid."""
    assert cli.main(["motion", "build", *argv, "--out", str(tmp_path / "x.npz")]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_29_dof_library(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, short_motions: list[HumanMotion]) -> None:
    """--dof 29 must retarget to all 29 joints, named in canonical order."""
    monkeypatch.setattr(build, "load_source", lambda *a, **k: (short_motions[:1], []))
    out = tmp_path / "lib29.npz"
    assert cli.main(["motion", "build", "--source", "builtin", "--dof", "29", "--out", str(out)]) == 0
    lib = load_motion_library(out)
    assert lib.num_dof == 29 and lib.joint_names == JOINT_NAMES_29 and lib.clips[0].joint_pos.shape[1] == 29


def shaken_motion(base: HumanMotion) -> HumanMotion:
    """A standing clip whose whole body is shaken sideways at 3 Hz by 5 cm: infeasible (no stance
    can push the body around that fast)."""
    t = np.arange(base.num_frames) / base.fps
    joints = base.joints_w.copy()
    joints[..., 1] += (0.05 * np.sin(2 * np.pi * 3.0 * t) * np.clip(t - 0.2, 0.0, 1.0))[:, None]
    return HumanMotion(name="shaken", joints_w=joints, fps=base.fps, captions=("a person shakes",), difficulty="easy")


def test_build_stores_the_check_and_strict_leaves_infeasible_clips_out(
        tmp_path: Path, capsys: pytest.CaptureFixture, monkeypatch: pytest.MonkeyPatch,
        short_motions: list[HumanMotion]) -> None:
    """Every clip's feasibility report goes into the header and each infeasible clip gets one
    line; --strict writes only the feasible ones; `motion info` shows the verdict."""
    motions = [short_motions[0], shaken_motion(short_motions[0])]
    monkeypatch.setattr(build, "load_source", lambda *a, **k: (motions, []))
    out = tmp_path / "all.npz"
    assert cli.main(["motion", "build", "--source", "builtin", "--out", str(out), "--json"]) == 0
    captured = capsys.readouterr()
    assert [ln for ln in captured.err.splitlines() if "infeasible" in ln] == [
        ln for ln in captured.err.splitlines() if ln.startswith("lwbc: infeasible shaken (kept): zmp")]
    summary = last_json(captured.out)
    assert summary["num_infeasible"] == 1 and summary["infeasible"][0]["clip"] == "shaken"
    lib = load_motion_library(out)
    assert lib.clip("stand_still").check["feasible"] and not lib.clip("shaken").check["feasible"]
    assert lib.clip("shaken").check["zmp_inside_share"] < 0.95
    assert cli.main(["motion", "info", str(out)]) == 0
    table = capsys.readouterr().out
    assert "verdict" in table and "infeasible" in table and " feasible" in table
    strict = tmp_path / "strict.npz"
    assert cli.main(["motion", "build", "--source", "builtin", "--out", str(strict), "--strict", "--json"]) == 0
    captured = capsys.readouterr()
    assert "lwbc: infeasible shaken (left out)" in captured.err
    assert last_json(captured.out)["left_out"] == ["shaken"]
    assert load_motion_library(strict).names == ("stand_still",)
    monkeypatch.setattr(build, "load_source", lambda *a, **k: (motions[1:], []))
    assert cli.main(["motion", "build", "--source", "builtin", "--out", str(tmp_path / "none.npz"), "--strict"]) == 2
    assert "none of the 1 clips is feasible" in capsys.readouterr().err


def test_info_marks_libraries_built_before_the_check(tmp_path: Path, capsys: pytest.CaptureFixture,
                                                    monkeypatch: pytest.MonkeyPatch,
                                                    short_motions: list[HumanMotion]) -> None:
    """A library whose clips carry no report (an older build) reads as 'unchecked', not feasible."""
    import dataclasses

    monkeypatch.setattr(build, "load_source", lambda *a, **k: (short_motions[:1], []))
    out = tmp_path / "lib.npz"
    assert cli.main(["motion", "build", "--source", "builtin", "--out", str(out)]) == 0
    lib = load_motion_library(out)
    old = dataclasses.replace(lib, clips=tuple(dataclasses.replace(c, check={}) for c in lib.clips))
    old.save(out)
    capsys.readouterr()
    assert cli.main(["motion", "info", str(out), "--json"]) == 0
    assert last_json(capsys.readouterr().out)["clips"][0]["verdict"] == "unchecked"


def test_cmu_daz_clip_starts_without_the_t_pose_blend(tmp_path: Path, capsys: pytest.CaptureFixture,
                                                      cmu_dir: Path) -> None:
    """A Daz-converted CMU clip built with `motion build --source bvh` has its blend-in from the
    T-pose trimmed (reported per clip), so its keypoints move slower than 3 m/s in the first 0.2 s
    (untrimmed, the hands swing at about 15 m/s)."""
    folder = tmp_path / "bvh"
    folder.mkdir()
    shutil.copy(cmu_dir / "bvh" / "05_01.bvh", folder / "05_01.bvh")
    out = tmp_path / "lib.npz"
    assert cli.main(["motion", "build", "--source", "bvh", str(folder), "--out", str(out), "--json"]) == 0
    captured = capsys.readouterr()
    trimmed = last_json(captured.out)["blend_in_trimmed"]
    assert trimmed == [{"clip": "05_01", "blend_in_frames": 4}] and "trimmed 4 blend-in frames" in captured.err
    clip = load_motion_library(out).clip("05_01")
    assert clip.source["blend_in_frames"] == 4 and clip.check["start_keypoint_speed_m_per_s"] < 3.0
