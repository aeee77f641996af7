"""Running suites end to end: result files, determinism, terminations, resume, policies, errors."""

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from lwbc.errors import LwbcError
from lwbc.cli.eval import run_eval
from lwbc.eval.policies import load_eval_policy
from lwbc.eval.runner import plan_episodes, run_batch
from lwbc.eval.suite import parse_suite

PERTURBED = """format_version = 1
name = "tiny"
[episodes]
length_s = {length_s}
seeds = 2
max_worlds = {max_worlds}
[perturbations]
randomization = true
pushes = true
push_interval_s = [0.1, 0.2]
[metrics]
names = ["success", "motion_quality", "keypoint_error_mm", "root_keypoint_error_mm", "joint_error_rad",
         "velocity_error_m_per_s", "jerk_m_per_s3", "foot_sliding_m_per_s"]
"""


def _suite(tmp_path: Path, length_s: float = 0.4, max_worlds: int = 256) -> str:
    path = tmp_path / "tiny.toml"
    path.write_text(PERTURBED.format(length_s=length_s, max_worlds=max_worlds))
    return str(path)


def _run(suite: str, policies: list[str], out: Path, library: Path, capsys: pytest.CaptureFixture, **kw) -> dict:
    assert run_eval(suite, policies, out=str(out), motions=str(library), as_json=True, **kw) == 0
    return json.loads(capsys.readouterr().out.strip().splitlines()[-1])


def test_result_folder_has_rows_and_summary(tmp_path, library_path, capsys) -> None:
    """metrics.csv holds one row per episode and metric; summary.json the aggregates with CIs."""
    result = _run(_suite(tmp_path), ["test:reference"], tmp_path / "out", library_path, capsys)
    rows = pd.read_csv(tmp_path / "out" / "metrics.csv")
    assert len(rows) == 2 * 2 * 8 and result["episodes"] == 4
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["format_version"] == 1 and summary["suite"]["name"] == "tiny"
    assert {"numpy", "mujoco", "torch"} <= set(summary["package_versions"])
    quality = summary["aggregates"]["test:reference"]["overall"]["motion_quality"]
    assert quality["ci_low"] <= quality["mean"] <= quality["ci_high"] and quality["n"] == 4
    assert set(summary["aggregates"]["test:reference"]["by_difficulty"]) == {"easy", "hard"}
    assert set(result["policies"]["test:reference"]["per_item"]) == {"stand_wave", "sway"}


def test_seeds_option_runs_more_episodes_per_clip_and_is_recorded(tmp_path, library_path, capsys) -> None:
    """--seeds N replaces the suite's seeds: N episodes per clip (named as the suite's seeds would name
    them, and more); summary.json records N; a resume with other seeds is refused; N < 1 is one clear error."""
    suite = _suite(tmp_path)
    result = _run(suite, ["test:reference"], tmp_path / "s3", library_path, capsys, seeds=3)
    assert result["episodes"] == 2 * 3
    summary = json.loads((tmp_path / "s3" / "summary.json").read_text())
    assert summary["seeds"]["seeds"] == 3 and summary["suite"]["config"]["episodes"]["seeds"] == 3
    _run(suite, ["test:reference"], tmp_path / "s2", library_path, capsys)
    three, two = (pd.read_csv(tmp_path / d / "metrics.csv") for d in ("s3", "s2"))
    assert set(two["episode"]) < set(three["episode"])
    with pytest.raises(LwbcError, match="different run"):
        run_eval(suite, ["test:reference"], out=str(tmp_path / "s3"), motions=str(library_path), resume=True, seeds=4)
    with pytest.raises(LwbcError, match="--seeds must be at least 1"):
        run_eval(suite, ["test:reference"], out=str(tmp_path / "s0"), motions=str(library_path), seeds=0)


def test_same_suite_same_seeds_identical_metrics(tmp_path, library_path, teacher_ckpt, capsys) -> None:
    """Reproducibility under randomisation and pushes: two runs write the same numbers."""
    suite = _suite(tmp_path)
    _run(suite, [str(teacher_ckpt)], tmp_path / "a", library_path, capsys)
    _run(suite, [str(teacher_ckpt)], tmp_path / "b", library_path, capsys)
    a, b = (pd.read_csv(tmp_path / d / "metrics.csv") for d in ("a", "b"))
    pd.testing.assert_frame_equal(a, b)
    assert a["value"].nunique() > 4  # seeds and clips differ, so the values do too


def test_termination_ends_the_episode_without_reset(eval_clips) -> None:
    """A robot that cannot follow a walking clip is terminated early and scored as a failure."""
    from clipfactory import make_clip

    clips = [*eval_clips, make_clip("walk", "hard", 2.0, 0.0, 0.0, walk_m_per_s=1.0)]
    suite = parse_suite('format_version = 1\nname = "t"\n[episodes]\nclips = ["walk", "stand_wave"]\n'
                        '[perturbations]\nrandomization = false\npushes = false\n')
    episodes = plan_episodes(suite, clips, 0.02)
    ended = {e.clip: (steps, term, m) for e, steps, term, m in run_batch(suite, clips, load_eval_policy("test:home"),
                                                                         episodes, seed=0)}
    steps, term, m = ended["walk"]
    assert term and steps < episodes[0].steps and m["success"] == 0.0
    assert ended["stand_wave"][0] == episodes[1].steps and ended["stand_wave"][2]["success"] == 1.0


def test_resume_finishes_an_interrupted_run(tmp_path, library_path, capsys) -> None:
    """Rows cut off by Ctrl-C are dropped and rerun; finished ones are kept; the end result is identical."""
    suite = _suite(tmp_path, max_worlds=2)
    _run(suite, ["test:reference"], tmp_path / "full", library_path, capsys)
    full = pd.read_csv(tmp_path / "full" / "metrics.csv")
    part = tmp_path / "part"
    _run(suite, ["test:reference"], part, library_path, capsys)
    kept = full[full["episode"] == full["episode"].iloc[0]]
    text = kept.to_csv(index=False) + "test:reference,sway#s1,sway,sw"  # a row cut mid-write
    (part / "metrics.csv").write_text(text)
    _run(suite, ["test:reference"], part, library_path, capsys, resume=True)
    resumed = pd.read_csv(part / "metrics.csv")
    key = ["episode", "metric"]
    pd.testing.assert_frame_equal(resumed.sort_values(key).reset_index(drop=True),
                                  full.sort_values(key).reset_index(drop=True))


def test_existing_results_need_resume(tmp_path, library_path, capsys) -> None:
    """Running into a finished folder must not silently mix two runs."""
    suite = _suite(tmp_path)
    _run(suite, ["test:reference"], tmp_path / "out", library_path, capsys)
    with pytest.raises(LwbcError, match="already holds results; pass --resume"):
        run_eval(suite, ["test:reference"], out=str(tmp_path / "out"), motions=str(library_path))


def test_student_and_teacher_compared_pairwise(tmp_path, library_path, teacher_ckpt, student_ckpt, capsys) -> None:
    """A student follows each clip's caption; a second policy gets paired differences against the first."""
    _run(_suite(tmp_path), [str(teacher_ckpt), str(student_ckpt)], tmp_path / "out", library_path, capsys)
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert [p["kind"] for p in summary["policies"]] == ["teacher", "cvae"]
    assert summary["policies"][1]["text_encoder"] == "hashing:64"
    assert len(summary["policies"][0]["sha256"]) == 64
    (comparison,) = summary["comparisons"]
    assert comparison["policy"] == "cvae" and comparison["baseline"] == "teacher"
    assert comparison["difference"]["motion_quality"]["n"] == 4
    rows = pd.read_csv(tmp_path / "out" / "metrics.csv")
    assert set(rows[rows["policy"] == "cvae"]["command"]) == {"stand wave", "sway"}


def test_onnx_teacher_matches_its_checkpoint(tmp_path, library_path, teacher_ckpt, eval_clips) -> None:
    """An exported teacher drives the task like the torch one (the residual is recovered exactly enough)."""
    from lwbc.policies.checkpoint import read_checkpoint
    from lwbc.policies.loading import build_module
    from lwbc.policies.export import export_onnx

    meta, state = read_checkpoint(teacher_ckpt)
    onnx_path = export_onnx(build_module(meta, state), meta, tmp_path / "teacher.onnx")["onnx"]
    suite = parse_suite(Path(_suite(tmp_path)).read_text(), "tiny.toml")
    episodes = plan_episodes(suite, eval_clips, 0.02)
    torch_m = [m for *_, m in run_batch(suite, eval_clips, load_eval_policy(str(teacher_ckpt)), episodes, 0)]
    onnx_m = [m for *_, m in run_batch(suite, eval_clips, load_eval_policy(onnx_path), episodes, 0)]
    for a, b in zip(torch_m, onnx_m):
        assert np.allclose([a[k] for k in a], [b[k] for k in a], rtol=1e-3, atol=1e-3)


def test_missing_checkpoint_is_one_clear_error(tmp_path, library_path) -> None:
    """A typo in --policy names the file."""
    with pytest.raises(LwbcError, match="nope.pt: checkpoint file not found"):
        run_eval("smoke", [str(tmp_path / "nope.pt")], out=str(tmp_path / "o"), motions=str(library_path))


def test_contract_mismatch_is_one_clear_error(tmp_path, teacher_ckpt) -> None:
    """A checkpoint built for another observation layout is refused before it runs."""
    import torch

    from lwbc.policies.checkpoint import META_KEY

    blob = torch.load(teacher_ckpt, weights_only=True)
    meta = json.loads(blob[META_KEY])
    meta["contract"]["layouts"]["reference"] = [["keypoints", 100]]
    blob[META_KEY] = json.dumps(meta)
    bad = tmp_path / "bad.pt"
    torch.save(blob, bad)
    with pytest.raises(LwbcError, match="bad.pt: observation contract does not match.*layouts.reference"):
        load_eval_policy(str(bad))


def test_teacher_rejected_by_a_commands_suite(eval_clips, teacher_ckpt) -> None:
    """A teacher needs a reference clip; a text-command suite says so instead of crashing."""
    suite = parse_suite('format_version = 1\nname = "c"\n[episodes]\nsource = "commands"\nlength_s = 0.2\n'
                        'commands = ["wave"]\n[metrics]\nnames = ["success"]\n')
    episodes = plan_episodes(suite, eval_clips, 0.02)
    with pytest.raises(LwbcError, match="runs text commands"):
        list(run_batch(suite, eval_clips, load_eval_policy(str(teacher_ckpt)), episodes, 0))


def test_commands_file_drives_a_student(tmp_path, library_path, student_ckpt, capsys) -> None:
    """--commands replaces a commands suite's list: one episode per command and seed."""
    suite = tmp_path / "cmd.toml"
    suite.write_text('format_version = 1\nname = "cmd"\n[episodes]\nsource = "commands"\nlength_s = 0.2\n'
                     '[perturbations]\nrandomization = false\npushes = false\n'
                     '[metrics]\nnames = ["success", "jerk_m_per_s3"]\n')
    commands = tmp_path / "commands.txt"
    commands.write_text("# test commands\nwalk forward\n\nwave the right hand\n")
    result = _run(str(suite), [str(student_ckpt)], tmp_path / "out", library_path, capsys, commands=str(commands))
    assert set(result["policies"]["cvae"]["per_item"]) == {"walk forward", "wave the right hand"}


def test_lwbc_eval_writes_the_report_beside_the_results(tmp_path, library_path, capsys) -> None:
    """The command writes report.md into the result folder and names it in its JSON."""
    from lwbc.cli import main

    out = tmp_path / "out"
    assert main(["eval", _suite(tmp_path), "--policy", "test:reference", "--out", str(out),
                 "--motions", str(library_path), "--json"]) == 0
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert result["report"] == str(out / "report.md") and (out / "report.md").read_text().startswith("# Evaluation")
