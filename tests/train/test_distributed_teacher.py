"""Multi-process PPO over gloo: ``torchrun --nproc-per-node 2 -m lwbc train teacher`` on tiny clips keeps
both ranks' parameters bit-identical after every update while each rank steps its own worlds; rank 0's
checkpoint resumes on one process; a resume with another number of worlds per rank is one error line.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from lwbc.errors import LwbcError
from lwbc.train import distributed
from lwbc.train.states import unpack_history

RUN_TIMEOUT_S = 600


@pytest.fixture(scope="module")
def motions(tmp_path_factory: pytest.TempPathFactory, tiny_clips) -> Path:
    """The two tiny 3 s clips as a motion library file."""
    from lwbc.motion.library import MotionLibrary
    from lwbc.robot.joints import JOINT_NAMES_27, KEYPOINT_NAMES

    lib = MotionLibrary(num_dof=27, joint_names=tuple(JOINT_NAMES_27), keypoint_names=tuple(KEYPOINT_NAMES),
                        fps=50.0, clips=tuple(tiny_clips))
    return lib.save(tmp_path_factory.mktemp("motions") / "tiny.npz")


def _train_args(motions: Path, out: Path, preset: str, iterations: int, envs: int = 2) -> list[str]:
    return ["-m", "lwbc", "train", "teacher", "--motions", str(motions), "--out", str(out), "--preset", preset,
            "--iterations", str(iterations), "--envs", str(envs), "--save-interval", "1", "--learning-epochs", "1",
            "--mini-batches", "1", "--json"]


def _run(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    # one thread per rank: two ranks share this machine's cores with whatever else runs on it
    env = dict(os.environ, OMP_NUM_THREADS="1")
    return subprocess.run(args, capture_output=True, text=True, timeout=RUN_TIMEOUT_S, cwd=cwd, env=env)


def _torchrun(*args: str) -> list[str]:
    # --standalone: a rendezvous on localhost at a free port, for one machine
    return [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc-per-node", "2", *args]


def _state(out: Path, iteration: int) -> dict:
    return torch.load(out / "checkpoints" / f"train_{iteration:06d}.pt", weights_only=True)


@pytest.mark.parametrize("preset", ["paper", "tracker"])
def test_two_ranks_stay_in_sync_and_rank_zero_resumes_on_one_process(motions, tmp_path, preset) -> None:
    """3 PPO iterations on 2 ranks: after every update both ranks' parameter digests are equal and
    change, their rollouts differ (own worlds, own seeds); the digest is that of the saved networks;
    only rank 0 wrote; its checkpoint continues on one process."""
    out = tmp_path / "run"
    done = _run(_torchrun(*_train_args(motions, out, preset, 3)), tmp_path)
    assert done.returncode == 0, done.stderr[-3000:]
    json_lines = [line for line in done.stdout.splitlines() if line.startswith("{")]
    assert len(json_lines) == 1 and json.loads(json_lines[0])["iterations"] == 3  # rank 0 alone printed
    state = _state(out, 3)
    assert state["world_size"] == 2 and len(state["ranks"]) == 1
    history = unpack_history(state)
    assert [row["iteration"] for row in history] == [1, 2, 3]
    for row in history:
        assert len(row["param_digests"]) == 2 and row["param_digests"][0] == row["param_digests"][1]
        assert len(set(row["rollout_digests"])) == 2
    assert len({row["param_digests"][0] for row in history}) == 3  # every update changed the networks
    saved = distributed.digest([*state["alg"]["actor_state_dict"].values(), *state["alg"]["critic_state_dict"].values()])
    assert saved == history[-1]["param_digests"][0]
    # each rank's own simulator: rank 1's saved worlds are not rank 0's
    assert not torch.equal(state["task_arrays"]["sim_state"], state["ranks"][0]["task_arrays"]["sim_state"])
    assert len(list((out / "tb").glob("events.out.tfevents.*"))) == 1 and (out / "teacher.pt").is_file()

    resumed = _run([sys.executable, *_train_args(motions, out, preset, 4), "--resume"], tmp_path)
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    assert json.loads(resumed.stdout.strip().splitlines()[-1])["iterations"] == 4
    assert "resuming a 2-process training state on 1" in resumed.stderr
    after = _state(out, 4)
    assert after["world_size"] == 1 and after["ranks"] == []
    assert [row["iteration"] for row in unpack_history(after)] == [1, 2, 3, 4]


def test_a_resume_with_another_number_of_worlds_is_one_error_line(motions, tmp_path) -> None:
    """Worlds per rank are part of the saved task state: --envs 3 on a 2-world run is refused."""
    out = tmp_path / "run"
    done = _run([sys.executable, *_train_args(motions, out, "paper", 1)], tmp_path)
    assert done.returncode == 0, done.stderr[-3000:]
    shutil.rmtree(out / "tb")
    again = _run([sys.executable, *_train_args(motions, out, "paper", 2, envs=3), "--resume"], tmp_path)
    errors = [line for line in again.stderr.splitlines() if line.startswith("lwbc: error:")]
    assert again.returncode == 2 and len(errors) == 1, again.stderr[-2000:]
    assert "2 worlds per process" in errors[0] and "--envs 2" in errors[0]


def test_world_size_without_torchrun_is_refused(monkeypatch) -> None:
    """WORLD_SIZE alone (no rank, no rendezvous address) is a clear error, not a hang."""
    monkeypatch.setenv("WORLD_SIZE", "2")
    for name in ("RANK", "LOCAL_RANK", "MASTER_ADDR", "MASTER_PORT"):
        monkeypatch.delenv(name, raising=False)
    with pytest.raises(LwbcError, match="torchrun"):
        distributed.setup()
    monkeypatch.setenv("WORLD_SIZE", "1")
    assert distributed.setup() == distributed.DistInfo()


def test_each_rank_gets_its_own_seed_and_a_share_of_the_cores() -> None:
    """Rank r simulates with seed + r; with 0 threads the machine's cores are split among its ranks."""
    from lwbc.tasks.tracking import make_task_cfg

    cfg = make_task_cfg(num_envs=4, seed=7)
    one = distributed.DistInfo()
    assert distributed.rank_task_cfg(cfg, one) is cfg
    rank1 = distributed.DistInfo(rank=1, world_size=4, local_rank=1, local_world_size=64)
    mine = distributed.rank_task_cfg(cfg, rank1)
    assert mine.seed == 8 and mine.threads == 1 and mine.num_envs == 4
    assert distributed.rank_threads(3, rank1) == 3
