"""MCAP recording of suite episodes: one readable file per finished episode, also when a run stops early."""

import json
from dataclasses import replace

import numpy as np
import pandas as pd

from lwbc.eval.recording import read_rollout
from lwbc.cli.eval import run_eval
from lwbc.eval.policies import load_eval_policy
from lwbc.eval.runner import episode_mcap_path, plan_episodes, run_batch
from lwbc.eval.suite import parse_suite

RECORDED = """format_version = 1
name = "rec"
[episodes]
length_s = {length_s}
seeds = 2
[perturbations]
randomization = false
pushes = false
[metrics]
names = ["success", "keypoint_error_mm"]
[recording]
mcap = true
"""


def test_suite_with_mcap_writes_one_readable_file_per_episode(tmp_path, library_path, student_ckpt, capsys) -> None:
    """Every (policy, clip, seed) gets a file that replay reads back with the episode's steps and metadata."""
    suite = tmp_path / "rec.toml"
    suite.write_text(RECORDED.format(length_s=0.3))
    assert run_eval(str(suite), ["test:reference", str(student_ckpt)], out=str(tmp_path / "out"),
                    motions=str(library_path), as_json=True) == 0
    capsys.readouterr()
    files = sorted(p.relative_to(tmp_path / "out" / "mcap").as_posix() for p in (tmp_path / "out").rglob("*.mcap"))
    assert files == [f"{policy}/{clip}_seed{k}.mcap" for policy in ("cvae", "test_reference")
                     for clip in ("stand_wave", "sway") for k in (0, 1)]
    rows = pd.read_csv(tmp_path / "out" / "metrics.csv").drop_duplicates(["policy", "episode"])
    steps = {(r.policy, r.episode): r.steps for r in rows.itertuples()}
    student = read_rollout(tmp_path / "out" / "mcap" / "cvae" / "sway_seed1.mcap")
    n = steps[("cvae", "sway#s1")]
    assert student.complete and len(student.time_s) == n and student.qpos.shape == (n, 34)
    assert student.commands[0]["text"] == "sway" and student.latent is not None
    assert student.reference_keypoint_pos_w is not None and student.reference_keypoint_pos_w.shape == (n, 7, 3)
    head = student.records["lwbc"]
    assert head["suite"] == "rec" and head["seed"] == "1" and head["episode"] == "sway#s1"
    assert head["checkpoint_sha256"] == load_eval_policy(str(student_ckpt)).sha256
    assert head["mujoco_version"] and head["numpy_version"]
    summary = student.records["summary"]
    assert json.loads(summary["steps"]) == n and set(json.loads(summary["metrics"])) == {"success",
                                                                                           "keypoint_error_mm"}
    reference = read_rollout(tmp_path / "out" / "mcap" / "test_reference" / "stand_wave_seed0.mcap")
    assert len(reference.time_s) == steps[("test:reference", "stand_wave#s0")] == 15
    assert reference.latent is None and reference.commands[0]["text"] == ""
    assert reference.records["lwbc"]["checkpoint_sha256"] == ""


def test_recorded_reference_keypoints_start_at_the_clip(tmp_path, eval_clips) -> None:
    """Step k logs the state the policy acted from and the reference of that same instant."""
    suite = parse_suite(RECORDED.format(length_s=0.1), "rec.toml")
    episodes = plan_episodes(suite, eval_clips, 0.02)[:2]
    list(run_batch(suite, eval_clips, load_eval_policy("test:reference"), episodes, 0, mcap_dir=tmp_path))
    rollout = read_rollout(episode_mcap_path(tmp_path, episodes[1], "clips"))
    clip = eval_clips[episodes[1].clip_index]
    np.testing.assert_allclose(rollout.reference_keypoint_pos_w[0], clip.keypoint_pos_w[0], atol=1e-9)
    np.testing.assert_allclose(rollout.time_s, np.arange(5) * 0.02, atol=1e-9)
    np.testing.assert_allclose(rollout.qpos[0, :3], clip.root_pos_w[0], atol=0.05)


def test_interrupted_batch_keeps_finished_files_and_removes_unfinished_ones(tmp_path, eval_clips) -> None:
    """Stopping mid-episode (Ctrl-C): the finished episode's file is complete; the unfinished one
    (no row in metrics.csv, so --resume records it again) leaves neither a file nor a temporary file."""
    suite = parse_suite(RECORDED.format(length_s=1.0), "rec.toml")
    first, second = plan_episodes(suite, eval_clips, 0.02)[:2]
    batch = [replace(first, steps=5), second]
    cut_path = episode_mcap_path(tmp_path, second, "clips")
    cut_path.write_bytes(b"\x89MCAP0\r\n an earlier recording")
    running = run_batch(suite, eval_clips, load_eval_policy("test:home"), batch, 0, mcap_dir=tmp_path)
    assert next(running)[0] == batch[0]  # the short episode ended; the other is mid-way
    assert len(list(tmp_path.glob(".*.tmp"))) == 1  # the unfinished episode is written aside
    running.close()  # what a Ctrl-C while the row is written does to the batch
    done = read_rollout(episode_mcap_path(tmp_path, first, "clips"))
    assert done.complete and len(done.time_s) == 5 and "summary" in done.records
    assert cut_path.read_bytes() == b"\x89MCAP0\r\n an earlier recording"
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([cut_path.name, episode_mcap_path(
        tmp_path, first, "clips").name])


def test_command_episodes_get_distinct_file_names(eval_clips, tmp_path) -> None:
    """Commands share a start clip and may differ only in punctuation; their files must not overwrite each other."""
    suite = parse_suite('format_version = 1\nname = "c"\n[episodes]\nsource = "commands"\nlength_s = 0.2\n'
                        'commands = ["walk forward", "walk-forward!", "wave/hand"]\n[metrics]\nnames = ["success"]\n')
    paths = [episode_mcap_path(tmp_path, e, "commands") for e in plan_episodes(suite, eval_clips, 0.02)]
    assert len(set(paths)) == 3 and all(p.parent == tmp_path for p in paths)
    assert paths[0].name.startswith("stand_wave_walk_forward-") and paths[0].name.endswith("_seed0.mcap")


def test_command_episodes_record_no_reference(tmp_path, eval_clips, student_ckpt) -> None:
    """A command episode's clip is only its start pose, so its file carries the command and no reference."""
    suite = parse_suite('format_version = 1\nname = "c"\n[episodes]\nsource = "commands"\nlength_s = 0.1\n'
                        'commands = ["wave the right hand"]\n[perturbations]\nrandomization = false\npushes = false\n'
                        '[metrics]\nnames = ["success"]\n[recording]\nmcap = true\n')
    (episode,) = plan_episodes(suite, eval_clips, 0.02)
    list(run_batch(suite, eval_clips, load_eval_policy(str(student_ckpt)), [episode], 0, mcap_dir=tmp_path))
    rollout = read_rollout(episode_mcap_path(tmp_path, episode, "commands"))
    assert rollout.reference_keypoint_pos_w is None and rollout.commands[0]["text"] == "wave the right hand"
    assert len(rollout.time_s) == 5 and rollout.latent is not None
