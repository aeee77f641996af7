"""`lwbc motion check`: the feasibility kernels (hand-computed), the verdict on real and broken
clips of the G1, and the command line (bad input is one line, exit status 2)."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import mujoco
import numpy as np
import pytest

from lwbc import cli
from lwbc.errors import LwbcError
from lwbc.motion.build import build_motion_library
from lwbc.motion.builtin import builtin_motions
from lwbc.motion.check import (
    CheckCfg, FeasibilityChecker, feet_on_floor, is_agile, planted_mask, polygon_margin, verdict_failures,
    zmp_from_wrench,
)
from lwbc.motion.library import MotionLibrary, write_motion_library

FPS = 50.0


@pytest.fixture(scope="module")
def checker() -> FeasibilityChecker:
    return FeasibilityChecker(27)


@pytest.fixture(scope="module")
def library() -> MotionLibrary:
    """Two built-in clips, retargeted and checked: one standing, one walking."""
    motions = [m for m in builtin_motions() if m.name in ("stand_still", "walk_forward")]
    lib, failures = build_motion_library(motions, progress=False)
    assert not failures
    return lib


def last_json(out: str) -> dict:
    return json.loads(out.strip().splitlines()[-1])


# ---------------------------------------------------------------- pure kernels

def test_zmp_of_a_static_body_is_below_its_centre_of_mass() -> None:
    """Holding a mass still takes its weight straight up: the ZMP is the centre of mass's shadow,
    whatever point the torque is taken about."""
    m, g = 2.0, 9.81
    com, point = np.array([0.1, -0.2, 0.8]), np.array([0.3, 0.1, 0.9])
    force = np.array([0.0, 0.0, m * g])
    torque = np.cross(com - point, force)
    assert np.allclose(zmp_from_wrench(force, torque, point), [0.1, -0.2])


def test_zmp_of_an_accelerating_body_moves_against_the_acceleration() -> None:
    """A 1 kg mass 1 m high accelerating at 2 m/s^2 (g = 10) has its ZMP 0.2 m behind it:
    x_zmp = x - z a / g; a floor force with no upward part has no ZMP (NaN)."""
    com = np.array([0.0, 0.0, 1.0])
    force = np.array([2.0, 0.0, 10.0])
    torque = np.cross(com, force)  # about the origin
    assert np.allclose(zmp_from_wrench(force, torque, np.zeros(3)), [-0.2, 0.0])
    assert np.isnan(zmp_from_wrench(np.array([1.0, 0.0, -1.0]), np.zeros(3), np.zeros(3))).all()


def test_polygon_margin_is_signed_distance_to_the_hull() -> None:
    """Inside: distance to the nearest edge; outside: minus the distance to the hull; a line or a
    point has no inside."""
    square = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0.5, 0.5]], dtype=float)
    assert polygon_margin(square, np.array([0.5, 0.5])) == pytest.approx(0.5)
    assert polygon_margin(square, np.array([0.9, 0.5])) == pytest.approx(0.1)
    assert polygon_margin(square, np.array([1.5, 0.5])) == pytest.approx(-0.5)
    assert polygon_margin(square, np.array([2.0, 2.0])) == pytest.approx(-np.sqrt(2.0))
    line = np.array([[0, 0], [1, 0], [0.5, 0.0]], dtype=float)
    assert polygon_margin(line, np.array([0.5, 0.3])) == pytest.approx(-0.3)
    assert polygon_margin(np.array([[1.0, 1.0]]), np.array([1.0, 2.0])) == pytest.approx(-1.0)
    assert polygon_margin(np.zeros((0, 2)), np.zeros(2)) == -np.inf
    assert polygon_margin(square, np.array([np.nan, 0.0])) == -np.inf


def test_a_foot_still_falling_onto_the_floor_is_not_on_it() -> None:
    """Within 4 mm of the floor and at rest: on the floor; still falling at 0.15 m/s: not yet."""
    cfg = CheckCfg()
    z = np.full((3, 2, 1), 0.05)
    z[:, 0, 0] = [0.002, 0.002, 0.002]  # left foot resting
    assert feet_on_floor(z, FPS, cfg).all()
    z[:, 0, 0] = [0.008, 0.005, 0.002]  # left foot falling 3 mm per frame
    assert feet_on_floor(z, FPS, cfg).tolist() == [False, False, False]


def test_planted_needs_a_still_low_foot_for_a_tenth_of_a_second() -> None:
    """A foot low and still for 6 frames is planted; 3 frames are too short; a sliding or a
    rising foot is not planted."""
    cfg = CheckCfg()
    height, vz, slide = np.full(20, 0.001), np.zeros(20), np.zeros(20)
    height[6:9] = 0.05
    slide[14:] = 0.5
    planted = planted_mask(height, vz, slide, FPS, cfg)
    assert planted[:6].all() and not planted[6:9].any() and planted[9:14].all() and not planted[14:].any()
    short = np.full(20, 0.05)
    short[5:8] = 0.001
    assert not planted_mask(short, vz, np.zeros(20), FPS, cfg).any()


def test_agile_clips_are_named_kicks_and_jumps() -> None:
    """The higher joint-speed limit belongs to kicks, jumps, hops and leaps, named or captioned."""
    assert is_agile("kick_right", ()) and is_agile("jump_in_place", ())
    assert is_agile("clip_07", ("a person hops on one foot",))
    assert not is_agile("walk_forward", ("a person walks forward",))
    assert not is_agile("kickstand_pose", ())


def _report(**changes: object) -> dict:
    base = {"zmp_inside_share": 0.99, "agile": False, "peak_joint_speed_rad_per_s": 5.0,
            "peak_joint_speed_joint": "left_knee_joint", "peak_joint_speed_t_s": 1.0, "limit_violations": 0,
            "stance_float_max_mm": 1.0}
    return {**base, **changes}


@pytest.mark.parametrize(("changes", "word"), [
    ({"zmp_inside_share": 0.94}, "zmp"), ({"peak_joint_speed_rad_per_s": 8.5}, "joint speed"),
    ({"limit_violations": 1}, "violations"), ({"stance_float_max_mm": 3.5}, "float"),
])
def test_each_threshold_fails_the_verdict(changes: dict, word: str) -> None:
    """Every threshold on its own breaks the verdict, naming itself; within them it passes."""
    cfg = CheckCfg()
    assert verdict_failures(_report(), cfg) == []
    failed = verdict_failures(_report(**changes), cfg)
    assert len(failed) == 1 and word in failed[0]


def test_kicks_and_jumps_may_move_faster() -> None:
    """9 rad/s fails a walk but not a jump (limit 12); 12.5 fails both."""
    cfg = CheckCfg()
    assert verdict_failures(_report(peak_joint_speed_rad_per_s=9.0), cfg)
    assert not verdict_failures(_report(peak_joint_speed_rad_per_s=9.0, agile=True), cfg)
    assert verdict_failures(_report(peak_joint_speed_rad_per_s=12.5, agile=True), cfg)


# ---------------------------------------------------------------- on the G1

def test_inverse_dynamics_zmp_of_the_standing_g1_is_under_its_centre_of_mass(checker: FeasibilityChecker) -> None:
    """At rest (zero velocity and acceleration) mj_inverse's base wrench must put the ZMP exactly
    under the model's centre of mass: this pins the wrench's frames and the torque's point."""
    m, d = checker.model, checker.data
    qpos = np.tile(m.key_qpos[m.key("home").id], (5, 1))
    qpos[:, 3:7] = [np.cos(0.3), 0.0, 0.0, np.sin(0.3)]  # a turned base: the torque is in its frame
    zmp, soles, load = checker._dynamics(qpos, FPS)
    d.qpos[:] = qpos[0]
    mujoco.mj_kinematics(m, d)
    mujoco.mj_comPos(m, d)
    assert np.allclose(zmp, d.subtree_com[1][:2], atol=1e-9)
    assert np.allclose(load, 1.0) and np.all(soles[..., 2].min(axis=2) < 0.004)


def test_built_in_clips_are_feasible(library: MotionLibrary, checker: FeasibilityChecker) -> None:
    """Standing and walking built-in clips pass every threshold (the library's whole point)."""
    for clip in library.clips:
        report = checker.check_clip(clip)
        assert report["feasible"], (clip.name, report["failed"])
        assert report["zmp_inside_share"] >= 0.95 and report["stance_float_max_mm"] <= 3.0
        assert clip.check == report  # the build stored the same report


def test_a_twenty_rad_per_s_joint_jump_fails(library: MotionLibrary, checker: FeasibilityChecker) -> None:
    """A knee that jumps 0.4 rad in one frame (20 rad/s) fails on joint speed, naming the joint."""
    clip = library.clip("stand_still")
    joints = clip.joint_pos.copy()
    k = library.joint_names.index("left_knee_joint")
    joints[100:, k] += 0.4
    report = checker.check_clip(dataclasses.replace(clip, joint_pos=joints))
    assert not report["feasible"]
    assert report["peak_joint_speed_rad_per_s"] == pytest.approx(20.0, rel=1e-3)
    assert any("left_knee_joint" in f for f in report["failed"])


def test_a_body_shaken_sideways_has_its_zmp_outside(library: MotionLibrary, checker: FeasibilityChecker) -> None:
    """The whole standing robot shaken sideways at 3 Hz by 4 cm needs a floor force no stance can
    give: the ZMP leaves the support polygon and the verdict fails on it."""
    clip = library.clip("stand_still")
    t = np.arange(clip.num_frames) / FPS
    root = clip.root_pos_w.copy()
    root[:, 1] += 0.04 * np.sin(2 * np.pi * 3.0 * t) * np.clip(t - 0.5, 0.0, 1.0)
    report = checker.check_clip(dataclasses.replace(clip, root_pos_w=root))
    assert report["zmp_inside_share"] < 0.95 and any("zmp" in f for f in report["failed"])


def test_a_floating_body_and_a_joint_past_its_limit_fail(library: MotionLibrary, checker: FeasibilityChecker) -> None:
    """Lifted 1 cm, planted feet float 10 mm; a joint past its limit is counted."""
    clip = library.clip("stand_still")
    lifted = clip.root_pos_w + np.array([0.0, 0.0, 0.01])
    report = checker.check_clip(dataclasses.replace(clip, root_pos_w=lifted))
    assert report["stance_float_max_mm"] == pytest.approx(10.0, abs=0.5) and not report["feasible"]
    joints = clip.joint_pos.copy()
    joints[50:60, 0] = checker.upper[0] + 0.05
    report = checker.check_clip(dataclasses.replace(clip, joint_pos=joints))
    assert report["limit_violations"] == 10 and report["near_limit_share"] >= 10 / clip.num_frames


def test_non_finite_clip_is_one_error(library: MotionLibrary, checker: FeasibilityChecker) -> None:
    """A clip holding NaN joints is refused with the frame named, not checked."""
    clip = library.clip("stand_still")
    joints = clip.joint_pos.copy()
    joints[7, 3] = np.nan
    with pytest.raises(LwbcError, match="frame 7"):
        checker.check_clip(dataclasses.replace(clip, joint_pos=joints))


# ---------------------------------------------------------------- command line

def test_check_command_reports_every_clip(tmp_path: Path, library: MotionLibrary,
                                          capsys: pytest.CaptureFixture) -> None:
    """`motion check LIB --json --plot DIR`: one report per clip, the thresholds, the worst
    figures, and one PNG per clip."""
    path = library.save(tmp_path / "lib.npz")
    assert cli.main(["motion", "check", str(path), "--json", "--plot", str(tmp_path / "plots")]) == 0
    out = last_json(capsys.readouterr().out)
    assert [r["clip"] for r in out["clips"]] == ["stand_still", "walk_forward"]
    assert out["all_feasible"] and out["num_feasible"] == 2
    assert out["thresholds"]["min_zmp_inside_share"] == 0.95 and out["thresholds"]["max_float_mm"] == 3.0
    assert out["worst_zmp_inside_share"] == min(r["zmp_inside_share"] for r in out["clips"])
    assert sorted(p.name for p in (tmp_path / "plots").iterdir()) == ["stand_still.png", "walk_forward.png"]
    assert cli.main(["motion", "check", str(path)]) == 0
    text = capsys.readouterr().out
    assert "verdict" in text and "feasible" in text and "8 rad/s" in text


def _one_line_error(capsys: pytest.CaptureFixture, argv: list[str], word: str) -> None:
    assert cli.main(argv) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("lwbc: error:") and word in lines[0]
    assert "Traceback" not in captured.err


def test_check_bad_input_is_one_line_exit_2(tmp_path: Path, library: MotionLibrary,
                                           capsys: pytest.CaptureFixture) -> None:
    """A missing file, a file that is not a library and a library with NaN joints each give one
    line on stderr and exit status 2."""
    _one_line_error(capsys, ["motion", "check", str(tmp_path / "missing.npz")], "no such motion library")
    text = tmp_path / "notes.npz"
    text.write_text("not an archive")
    _one_line_error(capsys, ["motion", "check", str(text)], "not an lwbc motion library")
    other = tmp_path / "other.npz"
    np.savez(other, weights=np.zeros(3))
    _one_line_error(capsys, ["motion", "check", str(other)], "not an lwbc motion library")
    clip = library.clip("stand_still")
    joints = clip.joint_pos.copy()
    joints[3, 2] = np.nan
    broken = dataclasses.replace(library, clips=(dataclasses.replace(clip, joint_pos=joints),))
    write_motion_library(broken, tmp_path / "nan.npz")
    _one_line_error(capsys, ["motion", "check", str(tmp_path / "nan.npz")], "NaN")


@pytest.mark.slow
def test_every_built_in_clip_is_feasible(capsys: pytest.CaptureFixture) -> None:
    """`lwbc motion check builtin --json`: every built-in clip passes every threshold."""
    assert cli.main(["motion", "check", "builtin", "--json"]) == 0
    out = last_json(capsys.readouterr().out)
    assert out["num_clips"] == 29 and out["all_feasible"], out["infeasible"]
    assert out["worst_zmp_inside_share"] >= 0.95 and out["worst_joint_speed_rad_per_s"] <= 8.0
    assert out["worst_agile_joint_speed_rad_per_s"] <= 12.0 and out["limit_violations"] == 0
    assert out["worst_float_mm"] <= 3.0
