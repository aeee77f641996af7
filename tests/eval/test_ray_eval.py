"""``lwbc eval --ray``: a local Ray cluster gives the local run's result folder, survives a killed worker,
loads the motion library and checkpoints once per worker, and bad input is one error line.

The smoke suite runs on four tiny clips named as the suite expects and a random CVAE with the
hashing text encoder, with test:stand as a second policy: 2 tracking batches and 7 experiments (plus stability and commands for test:stand).
Every Ray cluster here listens on 127.0.0.1 only and is stopped by the test that started it.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest
from clipfactory import make_clip

from lwbc.eval.distributed import check_address, is_loopback
from lwbc.errors import LwbcError

RUN_TIMEOUT_S = 600


@pytest.fixture(scope="module")
def inputs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """A motion library with the clips the smoke suite names, and a random CVAE student."""
    import torch

    from lwbc.motion.library import MotionLibrary
    from lwbc.policies.checkpoint import make_contract, make_meta, save_checkpoint
    from lwbc.policies.students import make_student, make_student_cfg
    from lwbc.robot.joints import JOINT_NAMES_27, KEYPOINT_NAMES

    root = tmp_path_factory.mktemp("ray_inputs")
    clips = [make_clip("stand_still", "easy", 1.2, 0.0, 0.0), make_clip("walk_forward", "easy", 1.2, 0.3, 0.01),
             make_clip("walk_forward_slow", "easy", 1.2, 0.2, 0.0), make_clip("jump_in_place", "hard", 1.2, 0.5, 0.02)]
    library = MotionLibrary(num_dof=27, joint_names=tuple(JOINT_NAMES_27), keypoint_names=tuple(KEYPOINT_NAMES),
                            fps=50.0, clips=tuple(clips)).save(root / "tiny.npz")
    torch.manual_seed(0)
    module = make_student(make_student_cfg("cvae", "compact", text_dim=64))
    meta = make_meta("cvae", module.cfg.to_dict(), make_contract(), text_encoder={"id": "hashing:64", "dim": 64})
    return {"root": root, "motions": library, "cvae": save_checkpoint(root / "cvae.pt", module, meta)}


def _command(inputs: dict[str, Path], out: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "lwbc", "eval", "smoke", "--motions", str(inputs["motions"]), "--policy",
            str(inputs["cvae"]), "--policy", "test:stand", "--out", str(out), "--json", *extra]


def _lwbc(inputs: dict[str, Path], out: Path, *extra: str, env: dict[str, str] | None = None
          ) -> subprocess.CompletedProcess:
    return subprocess.run(_command(inputs, out, *extra), capture_output=True, text=True, timeout=RUN_TIMEOUT_S,
                          cwd=inputs["root"], env=env)


def _result(stdout: str) -> dict:
    return json.loads(stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def local_run(inputs: dict[str, Path]) -> Path:
    """The smoke suite run locally: the reference every Ray run must reproduce."""
    out = inputs["root"] / "local"
    done = _lwbc(inputs, out)
    assert done.returncode == 0, done.stderr[-2000:]
    return out


def _assert_same_folder(a: Path, b: Path) -> None:
    """metrics.csv and summary.json byte for byte, and every MCAP file and artifact."""
    for name in ("metrics.csv", "summary.json"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    for sub in ("mcap", "artifacts"):
        files_a = sorted(p.relative_to(a) for p in (a / sub).rglob("*") if p.is_file())
        files_b = sorted(p.relative_to(b) for p in (b / sub).rglob("*") if p.is_file())
        assert files_a == files_b and files_a
        for rel in files_a:
            assert (a / rel).read_bytes() == (b / rel).read_bytes(), rel


def test_a_ray_run_gives_the_local_result_and_each_worker_loads_once(inputs, local_run) -> None:
    """2 workers on a local cluster: the same result folder as the local run; every worker fetched
    the motion library once and loaded each checkpoint once although it ran several units."""
    pytest.importorskip("ray")
    out = inputs["root"] / "ray"
    done = _lwbc(inputs, out, "--ray", "--ray-workers", "2")
    assert done.returncode == 0, done.stderr[-2000:]
    _assert_same_folder(local_run, out)
    ray = _result(done.stdout)["ray"]
    assert ray["address"] == "local" and ray["workers"] == 2 and ray["retries"] == 0
    loads = ray["worker_loads"]
    assert sum(w["units"] for w in loads) == 10  # 2 tracking batches, 6 CVAE experiments, stability and commands for test:stand
    assert max(w["units"] for w in loads) >= 2
    for worker in loads:
        assert worker["node"] == "127.0.0.1" and worker["motion_library_loads"] == 1
        assert worker["checkpoint_loads"] and set(worker["checkpoint_loads"].values()) == {1}


def _children(pid: int) -> list[int]:
    """Every process below ``pid`` (the local cluster's processes are children of the driver)."""
    parents: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                ppid = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            parents.setdefault(ppid, []).append(int(entry.name))
    out, todo = [], [pid]
    while todo:
        for child in parents.get(todo.pop(), []):
            out.append(child)
            todo.append(child)
    return out


def _busy_worker(pid: int) -> int | None:
    """A worker of the driver ``pid`` that is running a unit (Ray names the process after the method)."""
    for child in _children(pid):
        try:
            title = Path(f"/proc/{child}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        if title.startswith(("ray::EvalWorker.run_batch", "ray::EvalWorker.run_experiment")):
            return child
    return None


def test_a_worker_killed_mid_run_is_retried_and_resume_crosses_local_and_ray(inputs, local_run) -> None:
    """Resume on Ray a folder a local run left half done (the CVAE's tracking rows only), kill a worker
    while it runs a unit: the unit is retried and counted, and the folder equals the local run's."""
    pytest.importorskip("ray")
    out = inputs["root"] / "resumed"
    shutil.copytree(local_run, out)
    lines = (out / "metrics.csv").read_text().splitlines(keepends=True)
    kept = [lines[0]] + [line for line in lines[1:] if line.startswith("cvae,") and ",tracking," in line]
    assert 1 < len(kept) < len(lines)
    (out / "metrics.csv").write_text("".join(kept))
    (out / "summary.json").unlink()
    shutil.rmtree(out / "artifacts")
    log_out, log_err = (inputs["root"] / "resumed.out").open("w"), (inputs["root"] / "resumed.err").open("w")
    proc = subprocess.Popen(_command(inputs, out, "--resume", "--ray", "--ray-workers", "2"), stdout=log_out,
                            stderr=log_err, cwd=inputs["root"])
    victim, deadline = None, time.monotonic() + RUN_TIMEOUT_S
    try:
        while victim is None and proc.poll() is None and time.monotonic() < deadline:
            victim = _busy_worker(proc.pid)
            if victim is None:
                time.sleep(0.05)
        if victim is not None:
            os.kill(victim, signal.SIGKILL)
        rc = proc.wait(timeout=RUN_TIMEOUT_S)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        log_out.close()
        log_err.close()
    stderr = (inputs["root"] / "resumed.err").read_text()
    assert victim is not None, "no worker was seen running a unit: " + stderr[-1000:]
    assert rc == 0, stderr[-2000:]
    ray = _result((inputs["root"] / "resumed.out").read_text())["ray"]
    assert ray["retries"] >= 1 and len(ray["retried_units"]) == ray["retries"]
    assert "retrying on a new worker" in stderr
    _assert_same_folder(local_run, out)


def _one_error_line(done: subprocess.CompletedProcess, *needles: str) -> str:
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    assert done.returncode == 2, done.stderr[-2000:]
    assert len(lines) == 1 and lines[0].startswith("lwbc: error: "), done.stderr[-2000:]
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]


def test_without_ray_the_error_says_what_to_install(inputs, tmp_path) -> None:
    """An interpreter where ray cannot be imported: one line naming the extra, status 2, nothing run."""
    code = ("import sys; sys.modules['ray'] = None; from lwbc.cli import main; "
            f"sys.exit(main({_command(inputs, tmp_path / 'out', '--ray')[3:]!r}))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=RUN_TIMEOUT_S,
                          cwd=inputs["root"])
    _one_error_line(done, '--ray needs Ray', 'pip install -e ".[distributed]"')
    assert not (tmp_path / "out" / "metrics.csv").exists()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_an_unreachable_address_is_one_error_line(inputs, tmp_path) -> None:
    """Nothing listens at the address: the run stops at once with one line, before any file is written."""
    pytest.importorskip("ray")
    done = _lwbc(inputs, tmp_path / "out", "--ray", f"127.0.0.1:{_free_port()}")
    _one_error_line(done, "no Ray cluster answers there")
    assert not (tmp_path / "out").exists()


def test_address_parsing_and_loopback_detection() -> None:
    """A malformed address is refused with the valid forms; loopback addresses are recognised."""
    with pytest.raises(LwbcError, match="HOST:PORT"):
        check_address("no-port-here")
    assert is_loopback(None) and is_loopback("127.0.0.1:6379") and is_loopback("ray://localhost:10001")
    assert not is_loopback("10.1.2.3:6379") and not is_loopback("head.example:6379")


def test_a_cluster_without_lwbc_is_one_error_line(inputs, tmp_path) -> None:
    """A head node (ray start) whose Python cannot import lwbc: one line naming the node, status 2."""
    pytest.importorskip("ray")
    hide = tmp_path / "hide"
    hide.mkdir()
    (hide / "sitecustomize.py").write_text("import sys\nsys.modules['lwbc'] = None  # as if lwbc were not installed\n")
    # Ray's own fixed defaults (dashboard agent 52365, dashboard 8265, client 10001) must not be the GCS port
    port = _free_port()
    while port in (52365, 8265, 10001, 6379):
        port = _free_port()
    agent_port = _free_port()
    env = dict(os.environ, PYTHONPATH=str(hide), RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER="0",
               RAY_GRACEFUL_SHUTDOWN_DRAIN_TIMEOUT_S="0")
    ray_cli = Path(sys.executable).with_name("ray")
    # a short session folder: Ray's socket paths must stay within the 107 bytes of a Unix socket name
    session = Path(tempfile.mkdtemp(prefix="lwbc-ray-"))
    log = (tmp_path / "head.log").open("w")
    head = subprocess.Popen([str(ray_cli), "start", "--head", "--block", "--port", str(port), "--node-ip-address",
                             "127.0.0.1", "--num-cpus", "1", "--include-dashboard", "false", "--disable-usage-stats",
                             "--dashboard-agent-listen-port", str(agent_port),
                             "--temp-dir", str(session)], env=env, stdout=log, stderr=log, start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and head.poll() is None:
            try:
                socket.create_connection(("127.0.0.1", port), timeout=1).close()
                break
            except OSError:
                time.sleep(0.5)
        assert head.poll() is None, "ray start exited: " + (tmp_path / "head.log").read_text()[-2000:]
        done = _lwbc(inputs, tmp_path / "out", "--ray", f"127.0.0.1:{port}")
        _one_error_line(done, "cannot import lwbc", "install this lwbc there")
        assert not (tmp_path / "out").exists()
    finally:
        head.send_signal(signal.SIGTERM)
        try:
            head.wait(timeout=60)
        except subprocess.TimeoutExpired:
            os.killpg(head.pid, signal.SIGKILL)  # its own session: only the processes this test started
            head.wait()
        log.close()
        shutil.rmtree(session, ignore_errors=True)


def test_a_worker_without_the_checkpoint_file_loads_a_copy_of_its_bytes(tmp_path) -> None:
    """On another machine the driver's path is missing (or holds other bytes): the worker writes the
    bytes it was sent under the same file name; where the same file exists it is used as it is."""
    from lwbc.eval.ray_worker import _local_copy

    data = b"checkpoint bytes"
    here = tmp_path / "cvae.pt"
    here.write_bytes(data)
    assert _local_copy(str(here), data, tmp_path / "copies") == str(here)
    elsewhere = Path(_local_copy(str(tmp_path / "gone" / "cvae.onnx"), data, tmp_path / "copies"))
    assert elsewhere.name == "cvae.onnx" and elsewhere.read_bytes() == data
    here.write_bytes(b"another checkpoint")
    copy = Path(_local_copy(str(here), data, tmp_path / "copies"))
    assert copy != here and copy.read_bytes() == data
