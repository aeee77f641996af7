"""Rollout replay: reading MCAP back (whole or cut short), summaries, offscreen rendering."""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys
from functools import lru_cache
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from lwbc.analysis import replay
from lwbc.cli.replay import run_replay
from lwbc.cli.run import run_run
from lwbc.errors import LwbcError
from lwbc.eval.mcap_format import make_rollout_metadata
from lwbc.eval.mcap_log import RolloutWriter
from lwbc.eval.plan import parse_plan
from lwbc.eval.rollout import run_plan
from lwbc.policies.checkpoint import make_contract, make_meta, save_checkpoint
from lwbc.policies.loading import load_policy
from lwbc.policies.students import make_student, make_student_cfg
from lwbc.robot.g1 import build_g1_model, make_g1_cfg
from lwbc.robot.joints import JOINT_NAMES_27
from lwbc.text.encoders import make_text_encoder

PLAN = "walk forward: 0.6\nwave the right hand: 0.6\n"
GL_PROBE = ("import mujoco; m = mujoco.MjModel.from_xml_string('<mujoco><worldbody><geom size=\"0.1\"/>"
            "</worldbody></mujoco>'); r = mujoco.Renderer(m, 16, 16); d = mujoco.MjData(m); "
            "mujoco.mj_forward(m, d); r.update_scene(d); r.render()")


@lru_cache(maxsize=1)
def working_gl_backend() -> str | None:
    """The first of MUJOCO_GL=egl / osmesa that renders here (probed in a fresh process), or None."""
    for backend in replay.GL_BACKENDS:
        env = dict(os.environ, MUJOCO_GL=backend)
        probe = subprocess.run([sys.executable, "-c", GL_PROBE], env=env, capture_output=True, timeout=120)
        if probe.returncode == 0:
            return backend
    return None


def needs_gl() -> str:
    """Skip (saying what to install) unless an offscreen OpenGL backend works."""
    backend = working_gl_backend()
    if backend is None:
        pytest.skip(f"no offscreen OpenGL: neither MUJOCO_GL=egl nor osmesa renders here; {replay.GL_INSTALL_HINT}")
    return backend


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> SimpleNamespace:
    """A randomly initialised compact CVAE (hashing text) run through a 1.2 s plan, recorded."""
    root = tmp_path_factory.mktemp("replay")
    torch.manual_seed(1)
    cfg = make_student_cfg("cvae", "compact", text_dim=32)
    meta = make_meta("cvae", cfg.to_dict(), make_contract(), make_text_encoder("hashing", dim=32))
    ckpt = save_checkpoint(root / "student.pt", make_student(cfg), meta)
    out = root / "run.mcap"
    result = run_plan(load_policy(ckpt), parse_plan(PLAN, "plan.txt"), out, seed=5, checkpoint=ckpt)
    return SimpleNamespace(root=root, ckpt=ckpt, out=out, result=result)


def chunk_offsets(path: Path) -> list[tuple[int, int]]:
    """(start offset, length) of the file's data chunks, in file order (from the MCAP chunk index)."""
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    return sorted((c.chunk_start_offset, c.chunk_length) for c in summary.chunk_indexes)


def middle_of_last_chunk(path: Path) -> int:
    """A byte offset inside the file's last data chunk."""
    chunks = chunk_offsets(path)
    assert len(chunks) >= 2
    return chunks[-1][0] + chunks[-1][1] // 2


def cut_copy(src: Path, dst: Path, keep_bytes: int) -> Path:
    """A copy of the first ``keep_bytes`` bytes: what a run killed mid-write leaves behind."""
    dst.write_bytes(src.read_bytes()[:keep_bytes])
    return dst


def test_read_back_matches_the_run(recorded: SimpleNamespace) -> None:
    """Replay sees every step the run took, ending on the state before the last action."""
    r = replay.read_rollout(recorded.out)
    assert r.complete and r.warning is None and r.qpos.shape == (60, 34) and r.latent.shape == (60, 128)
    np.testing.assert_allclose(r.time_s, np.arange(60) * 0.02, atol=1e-12)
    assert [c["text"] for c in r.commands] == ["walk forward", "wave the right hand"]


def test_summary_equals_what_the_run_printed(recorded: SimpleNamespace) -> None:
    """`lwbc replay --summary` must report the same falls and metrics as the run itself."""
    from lwbc.eval.rollout import FIDELITY_KEYS

    replayed = replay.summarize_rollout(replay.read_rollout(recorded.out))
    # command fidelity is the run's own report (it needs the reference library); replay recomputes the rest
    expected = {k: v for k, v in recorded.result.summary.items()
                if k not in ("out_mcap", "randomization", *FIDELITY_KEYS)}
    # pytest.approx compares flat mappings only (newer pytest refuses nested ones): per-command rows apart
    commands = expected.pop("commands")
    assert {k: replayed[k] for k in expected} == pytest.approx(expected)
    assert len(replayed["commands"]) == len(commands)
    for got, want in zip(replayed["commands"], commands):
        assert got == pytest.approx({k: v for k, v in want.items() if k not in FIDELITY_KEYS})


def test_truncated_file_replays_up_to_last_complete_step_with_warning(recorded: SimpleNamespace) -> None:
    """A killed run keeps everything before its last flush, and says the file was cut."""
    full = replay.read_rollout(recorded.out)
    cut = replay.read_rollout(cut_copy(recorded.out, recorded.root / "cut.mcap", middle_of_last_chunk(recorded.out)))
    assert not cut.complete and "file ends early" in cut.warning
    assert 0 < len(cut.time_s) < len(full.time_s)
    np.testing.assert_array_equal(cut.qpos, full.qpos[:len(cut.time_s)])
    summary = replay.summarize_rollout(cut)
    assert summary["planned_duration_s"] == pytest.approx(1.2) and summary["duration_s"] < 1.2


def test_file_cut_before_any_step_is_a_clear_error(recorded: SimpleNamespace) -> None:
    """Nothing to replay must be said plainly, naming the file."""
    with pytest.raises(LwbcError, match="cut0.mcap: no complete control step"):
        replay.read_rollout(cut_copy(recorded.out, recorded.root / "cut0.mcap", chunk_offsets(recorded.out)[0][0] + 10))
    with pytest.raises(LwbcError, match="no lwbc rollout metadata"):
        replay.read_rollout(cut_copy(recorded.out, recorded.root / "cut1.mcap", 40))


def test_non_mcap_and_missing_files_are_rejected(tmp_path: Path) -> None:
    """Pointing replay at the wrong file gives one line, not a traceback."""
    (tmp_path / "x.mcap").write_text("hello, this is not mcap at all")
    with pytest.raises(LwbcError, match="not an MCAP file"):
        replay.read_rollout(tmp_path / "x.mcap")
    with pytest.raises(LwbcError, match="not found"):
        replay.read_rollout(tmp_path / "none.mcap")


def test_other_format_version_names_both_versions(tmp_path: Path) -> None:
    """A rollout from a future lwbc is refused with both version numbers in the message."""
    model = build_g1_model(make_g1_cfg(27))
    meta = dict(make_rollout_metadata(suite="unit", seed=0), format_version="99")
    with RolloutWriter(tmp_path / "v99.mcap", model, meta, JOINT_NAMES_27, 0.02):
        pass
    with pytest.raises(LwbcError, match="version '99'.*reads versions 1, 2"):
        replay.read_rollout(tmp_path / "v99.mcap")


def test_reference_tracking_metrics_from_logged_reference(tmp_path: Path) -> None:
    """With the robot's own keypoints as reference the error is zero and the tracking kernel one."""
    model = build_g1_model(make_g1_cfg(27))
    qpos = np.tile(model.key("home").qpos, (4, 1))
    qpos[:, 0] = np.linspace(0.0, 0.3, 4)
    own = replay.robot_keypoints(model, qpos)
    with RolloutWriter(tmp_path / "ref.mcap", model, make_rollout_metadata(suite="unit", seed=0),
                       JOINT_NAMES_27, 0.02) as writer:
        for k in range(4):
            writer.log_step(0.02 * k, qpos[k], np.zeros(model.nv), qpos[k, 7:],
                            {"text": "walk", "index": 0, "start_s": 0.0, "duration_s": 0.08},
                            reference_keypoint_pos_w=own[k] + (0.1 if k == 3 else 0.0))
    s = replay.summarize_rollout(replay.read_rollout(tmp_path / "ref.mcap"))
    assert s["mean_keypoint_err_m"] == pytest.approx(0.1 * np.sqrt(3) / 4, rel=1e-6)
    assert s["base_travel_m"] == pytest.approx(0.3) and s["falls"] == 0


def test_run_and_replay_summary_commands_print_json(recorded: SimpleNamespace, tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str],
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    """`lwbc run ... -` reads stdin and writes MCAP; `lwbc replay --summary --json` reports it."""
    monkeypatch.chdir(tmp_path)
    assert run_run(str(recorded.ckpt), "-", seed=2, no_randomization=True, as_json=True,
                   stdin=io.StringIO("stand still: 0.2\n")) == 0
    ran = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert ran["steps"] == 10 and (tmp_path / "plan.mcap").is_file() and ran["randomization"] is False
    assert run_replay("plan.mcap", summary=True, as_json=True) == 0
    replayed = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert replayed["falls"] == ran["falls"] and replayed["commands"][0]["text"] == "stand still"
    assert replayed["seed"] == 2 and len(replayed["checkpoint_sha256"]) == 64


def test_replay_without_out_or_summary_is_refused(recorded: SimpleNamespace) -> None:
    """Replay must be told where the video goes (or to summarise only)."""
    with pytest.raises(LwbcError, match="--out"):
        run_replay(str(recorded.out))


def render_in_fresh_process(rollout: Path, out: Path, backend: str) -> subprocess.CompletedProcess[str]:
    """Run `run_replay` where MuJoCo has not been imported yet, as the CLI does."""
    code = (f"from lwbc.cli.replay import run_replay; "
            f"run_replay({str(rollout)!r}, {str(out)!r}, width=64, height=48, max_frames=3, as_json=True)")
    return subprocess.run([sys.executable, "-c", code], env=dict(os.environ, MUJOCO_GL=backend),
                          capture_output=True, text=True, timeout=240)


def test_render_png_frames(recorded: SimpleNamespace, tmp_path: Path) -> None:
    """Replay into a folder writes one PNG per frame showing the robot (not a blank image)."""
    import imageio.v2 as imageio

    proc = render_in_fresh_process(recorded.out, tmp_path / "frames", needs_gl())
    assert proc.returncode == 0, proc.stderr
    frames = sorted((tmp_path / "frames").glob("frame_*.png"))
    assert [f.name for f in frames] == ["frame_00000.png", "frame_00001.png", "frame_00002.png"]
    image = imageio.imread(frames[0])
    assert image.shape == (48, 64, 3) and image.std() > 5
    assert json.loads(proc.stdout.strip().splitlines()[-1])["render"]["frames"] == 3


def test_render_mp4(recorded: SimpleNamespace, tmp_path: Path) -> None:
    """Replay into .mp4 writes a video that decodes back to the rendered frames."""
    import imageio.v2 as imageio

    proc = render_in_fresh_process(recorded.out, tmp_path / "run.mp4", needs_gl())
    assert proc.returncode == 0, proc.stderr
    reader = imageio.get_reader(tmp_path / "run.mp4")
    frames = [f for f in reader]
    reader.close()
    assert len(frames) == 3 and frames[0].shape == (48, 64, 3)


def test_odd_video_size_is_refused(recorded: SimpleNamespace, tmp_path: Path) -> None:
    """H.264 needs even frame sizes; say so before rendering anything."""
    with pytest.raises(LwbcError, match="even for video"):
        replay.render_rollout(replay.read_rollout(recorded.out), tmp_path / "x.mp4", width=63, height=48)
