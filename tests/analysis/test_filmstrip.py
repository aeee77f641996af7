"""Filmstrips of recorded rollouts: frame choice, row labels from the episode record, one PNG that shows the robot."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from clipfactory import make_clip

from lwbc.analysis.filmstrip import frame_steps, render_filmstrip, row_label
from lwbc.analysis.replay import read_rollout
from lwbc.errors import LwbcError
from lwbc.motion.library import MotionLibrary
from lwbc.robot.joints import JOINT_NAMES_27, KEYPOINT_NAMES

SUITE = ('format_version = 1\nname = "fs"\n[episodes]\nseeds = 1\n[perturbations]\nrandomization = false\n'
         'pushes = false\n[metrics]\nnames = ["success"]\n[recording]\nmcap = true\n')


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """A standing and a 1 m/s walking clip, recorded for the robot on a stand: it passes one, loses the other."""
    from lwbc.cli.eval import run_eval

    root = tmp_path_factory.mktemp("filmstrip")
    clips = (make_clip("stand_wave", "easy", 1.2, 0.5, 0.0), make_clip("walk_off", "easy", 1.2, 0.0, 0.0, 1.0))
    lib = MotionLibrary(num_dof=27, joint_names=tuple(JOINT_NAMES_27), keypoint_names=tuple(KEYPOINT_NAMES),
                        fps=50.0, clips=clips).save(root / "lib.npz")
    (root / "s.toml").write_text(SUITE)
    assert run_eval(str(root / "s.toml"), ["test:stand"], out=str(root / "out"), motions=str(lib)) == 0
    return {p.stem.split("_seed")[0]: p for p in (root / "out" / "mcap" / "test_stand").glob("*.mcap")}


def test_frames_are_evenly_spaced_from_first_to_last_step() -> None:
    """Both ends are shown; a rollout shorter than the strip shows each step once."""
    assert frame_steps(60, 5).tolist() == [0, 15, 30, 44, 59]
    assert frame_steps(3, 5).tolist() == [0, 1, 2]
    with pytest.raises(LwbcError):
        frame_steps(0, 5)


def test_row_label_says_how_the_episode_ended(recorded: dict[str, Path]) -> None:
    """The standing clip reads ok; the walk the robot never made reads its failure reason and time."""
    assert row_label(read_rollout(recorded["stand_wave"])) == "stand_wave\nok"
    lost = row_label(read_rollout(recorded["walk_off"]))
    assert lost.startswith("walk_off\nlost tracking at ") and lost.endswith(" s")


def test_bad_requests_are_refused_before_rendering(recorded: dict[str, Path], tmp_path: Path) -> None:
    """Wrong suffix, no rollouts, too many frames, or a file that is not a rollout: one clear error, no file."""
    mcap = str(recorded["stand_wave"])
    for kwargs, match in (({"out": tmp_path / "x.jpg"}, r"\.png"), ({"paths": []}, "1 to 16 rollouts"),
                          ({"frames": 50}, "frames must be")):
        args = {"paths": [mcap], "out": tmp_path / "f.png", **kwargs}
        with pytest.raises(LwbcError, match=match):
            render_filmstrip(**args)
    (tmp_path / "not.mcap").write_text("hello")
    with pytest.raises(LwbcError):
        render_filmstrip([str(tmp_path / "not.mcap")], tmp_path / "f.png")
    assert not list(tmp_path.glob("*.png"))


def test_filmstrip_png_shows_the_robot_in_every_row(recorded: dict[str, Path], tmp_path: Path) -> None:
    """Rendered in a fresh process (MuJoCo picks its GL backend on import): a grid whose rows are not blank."""
    from test_replay import needs_gl

    backend = needs_gl()
    out = tmp_path / "strip.png"
    paths = [str(recorded["stand_wave"]), str(recorded["walk_off"])]
    code = ("import json; from lwbc.analysis.filmstrip import render_filmstrip, render_frames, frame_steps; "
            "from lwbc.analysis.replay import read_rollout; "
            f"rs = [read_rollout(p) for p in {paths!r}]; "
            "raw = [float(im.std()) for r in rs for im in render_frames(r, frame_steps(len(r.time_s), 3), 96, 72)]; "
            f"print(json.dumps(dict(render_filmstrip({paths!r}, {str(out)!r}, frames=3, width=96, height=72), raw=raw)))")
    proc = subprocess.run([sys.executable, "-c", code], env=dict(os.environ, MUJOCO_GL=backend),
                          capture_output=True, text=True, timeout=240, check=False)
    assert proc.returncode == 0, proc.stderr[-2000:]
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert [r["frames"] for r in result["rows"]] == [3, 3]
    assert len(result["raw"]) == 6 and min(result["raw"]) > 5  # every frame drawn shows something, none blank
    import imageio.v2 as imageio

    image = imageio.imread(out)
    assert image.shape[1] == 3 * 96 and image.shape[0] >= 2 * 72  # 3 frames wide, 2 rows high


def test_cli_refuses_to_overwrite_an_input_and_needs_a_png(recorded: dict[str, Path], tmp_path: Path,
                                                           capsys: pytest.CaptureFixture) -> None:
    """`lwbc filmstrip` with --out naming one of its rollouts, or not a .png: one error line, exit 2, input kept."""
    from lwbc.cli import main

    mcap = recorded["stand_wave"]
    before = mcap.read_bytes()
    for out in (str(mcap), str(tmp_path / "strip.jpg")):
        assert main(["filmstrip", str(mcap), "--out", out]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("lwbc: error:")
    assert mcap.read_bytes() == before and not list(tmp_path.iterdir())
