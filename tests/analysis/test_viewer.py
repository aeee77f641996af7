"""`lwbc view`: the page in a real (headless Chromium) browser shows the robot and the controls; bad inputs."""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from lwbc.cli import main

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
PAGE_TEXTS = ("play / pause", "speed", "time (s)", "walk forward", "base height", "keypoint error")
CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
                  "--window-size=1280,800", "--virtual-time-budget=20000", "--hide-scrollbars"]


def random_student(path: Path) -> Path:
    """A randomly initialised compact CVAE with the hashing encoder, saved as a checkpoint."""
    import torch

    from lwbc.policies.checkpoint import make_contract, make_meta, save_checkpoint
    from lwbc.policies.students import make_student, make_student_cfg
    from lwbc.text.encoders import make_text_encoder

    torch.manual_seed(0)
    cfg = make_student_cfg("cvae", "compact", text_dim=32)
    meta = make_meta("cvae", cfg.to_dict(), make_contract(), make_text_encoder("hashing", dim=32))
    return save_checkpoint(path, make_student(cfg), meta)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture(scope="module")
def rollout_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 1 s rollout written directly: the robot at home sways, the reference ghost 0.4 m to its left."""
    from lwbc.eval.mcap_format import make_rollout_metadata
    from lwbc.eval.mcap_log import RolloutWriter
    from lwbc.robot.g1 import build_g1_model, make_g1_cfg
    from lwbc.robot.joints import JOINT_NAMES_27

    model = build_g1_model(make_g1_cfg())
    home = model.key("home").qpos.copy()
    out = tmp_path_factory.mktemp("view") / "run.mcap"
    with RolloutWriter(out, model, make_rollout_metadata(suite="unit", seed=0, policy_kind="cvae"), JOINT_NAMES_27,
                       0.02) as writer:
        for k in range(50):
            q = home.copy()
            q[7:] += 0.2 * np.sin(0.2 * k)
            ref = home.copy()
            ref[1] += 0.4
            writer.log_step(0.02 * k, q, np.zeros(model.nv), q[7:], {"text": "walk forward", "index": 0,
                                                                      "start_s": 0.0, "duration_s": 1.0},
                            reference_keypoint_pos_w=np.zeros((7, 3)), reference_qpos=ref,
                            torques_nm=np.zeros(27))
    return out


def _serve(args: list[str], port: int) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2])}
    proc = subprocess.Popen([sys.executable, "-m", "lwbc.cli", "view", *args, "--port", str(port), "--seconds", "120"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=env)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise AssertionError(f"lwbc view exited early: {proc.stdout.read().decode()[-2000:]}")  # type: ignore[union-attr]
        with socket.socket() as probe:
            if probe.connect_ex(("127.0.0.1", port)) == 0:
                return proc
        time.sleep(0.3)
    proc.terminate()
    raise AssertionError("lwbc view did not start serving within 60 s")


def robot_pixels(image: np.ndarray) -> int:
    """Red-dominant pixels in the 3-D area: the robot is orange; background and grid are grey, the ghost green."""
    area = image[200:740, 330:930, :3].astype(np.int32)
    r, g, b = area[..., 0], area[..., 1], area[..., 2]
    return int(((r > g + 50) & (r > b + 50)).sum())


@pytest.mark.skipif(CHROMIUM is None, reason="headless Chromium not installed (Debian package 'chromium')")
def test_page_shows_robot_and_controls_in_chromium(rollout_file: Path, tmp_path: Path) -> None:
    """Chromium loads the page: the screenshot shows the robot (not a blank canvas), the DOM the timeline controls."""
    import imageio.v2 as imageio

    port = _free_port()
    proc = _serve([str(rollout_file)], port)
    shot, image, dom = tmp_path / "view.png", None, ""
    try:
        for _ in range(8):  # a loaded machine can take the screenshot before the page has drawn: try again
            subprocess.run([CHROMIUM, *CHROMIUM_FLAGS, f"--screenshot={shot}", f"http://127.0.0.1:{port}"],
                           capture_output=True, timeout=120, check=False)
            image = imageio.imread(shot)
            if robot_pixels(image) > 1500:
                break
        for _ in range(8):  # the panel arrives over the page's websocket: a busy machine may need more tries
            dom = subprocess.run([CHROMIUM, *CHROMIUM_FLAGS, "--dump-dom", f"http://127.0.0.1:{port}"],
                                 capture_output=True, text=True, timeout=120, check=False).stdout
            if all(text in dom for text in PAGE_TEXTS):
                break
            time.sleep(2.0)
    finally:
        proc.terminate()
        proc.wait(timeout=30)
    assert image is not None and image.shape[:2] == (800, 1280)
    assert robot_pixels(image) > 1500, "no robot in the 3-D view"
    for text in PAGE_TEXTS:
        assert text in dom, f"{text!r} not on the page"


def test_blank_canvas_has_no_robot_pixels() -> None:
    """The screenshot check itself: a grey page with a grid, even with the green ghost drawn, scores zero."""
    page = np.full((800, 1280, 3), 245, np.uint8)
    page[::40] = 200
    page[300:600, 500:700] = (168, 236, 182)  # the translucent ghost over white
    assert robot_pixels(page) == 0
    page[300:400, 500:560] = (200, 80, 30)
    assert robot_pixels(page) == 6000


def test_taken_port_is_one_line(rollout_file: Path, capsys: pytest.CaptureFixture) -> None:
    """Another server on the port: one error naming it, exit status 2, nothing served."""
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen(1)
        port = taken.getsockname()[1]
        assert main(["view", str(rollout_file), "--port", str(port)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("lwbc: error:") and f"port {port}" in err[0] and "in use" in err[0]


def test_missing_and_foreign_files_are_one_line(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """A missing file and an MCAP that lwbc did not write: one line each, exit status 2."""
    from mcap.writer import Writer

    assert main(["view", str(tmp_path / "nope.mcap")]) == 2
    assert "not found" in capsys.readouterr().err
    foreign = tmp_path / "foreign.mcap"
    with open(foreign, "wb") as f:
        writer = Writer(f)
        writer.start()
        schema = writer.register_schema("x", "jsonschema", b"{}")
        channel = writer.register_channel("/other", "json", schema)
        writer.add_message(channel, log_time=0, publish_time=0, data=b"{}")
        writer.finish()
    assert main(["view", str(foreign)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no lwbc rollout metadata" in err[0]


def test_live_play_steps_the_robot(tmp_path: Path, tiny_clips: list) -> None:
    """--policy/--text: the student runs at real time for the serving time and the robot moves."""
    from lwbc.analysis.viewer import view_live

    ckpt = random_student(tmp_path / "student.pt")
    result = view_live(str(ckpt), "walk forward", port=_free_port(), serve_s=2.0, reference_clips=tiny_clips)
    assert 0.4 < result["simulated_s"] <= 2.2


def test_live_play_needs_a_student_and_text(capsys: pytest.CaptureFixture) -> None:
    """A teacher cannot follow text; a file and --policy together are refused."""
    assert main(["view", "--policy", "teacher", "--text", "walk", "--port", str(_free_port())]) == 2
    assert "student" in capsys.readouterr().err
    assert main(["view", "x.mcap", "--policy", "cvae"]) == 2
    assert "not both" in capsys.readouterr().err
