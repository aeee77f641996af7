"""The examples of issue #16 ("Nothing lost, nothing unexplained"), each through the real command line.

Every refusal must be one ``lwbc: error:`` line with exit status 2, within 2 s of CPU time, and
leave every file as it was; valid inputs must give the right result. Examples whose test already
runs the command line elsewhere are listed here and not repeated:

- ``motion build --out`` a source ``.bvh`` or an existing ``.txt``; ``--fps inf``; ``export --onnx``
  an unrelated file; ``run --out`` its plan or checkpoint; ``run --text-rate 0``; ``tsne --out``
  a folder; ``train teacher`` / ``eval --out`` a file: ``tests/cli/test_output_paths.py``;
- suite ``seeds = 100000000`` and ``length_s = 1e9``; a plan line ``walk: 1e9`` (parser);
  ``replay --width 100000``; a bad ``[stability]`` clip: ``tests/cli/test_limits.py``;
- ``motion info`` of a 0-byte ``.npz`` and of a library with NaN joints: ``tests/motion/test_library_nan.py``;
- one-line errors, colour codes removed, internal errors logged, ``--version``: ``tests/cli/test_error_format.py``;
- byte-identical ``--resume`` after SIGINT: ``tests/eval/test_resume_identical.py`` (slow).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
from cli_harness import assert_refused, lwbc, snapshot

GENERALIZATION_SUITE = """format_version = 1
name = "unseen"
[episodes]
length_s = 0.2
[generalization]
commands = [["similar", "walk_forwrd", "walk slowly"], ["moderate", "sway", "rock from side to side"]]
length_s = 0.2
"""


def _refused_unchanged(argv_of, shared: Path, work: Path, *fragments: str, env: dict[str, str] | None = None,
                       cpu_limit_s: float | None = 2.0) -> None:
    before = snapshot(shared, work)
    run = lwbc(*argv_of(shared, work), cwd=work, env=env)
    assert_refused(run, *fragments, cpu_limit_s=cpu_limit_s)
    assert snapshot(shared, work) == before


# -- an output that overwrites an input, and output paths that used to crash ---------------------------

@pytest.mark.parametrize(("argv_of", "fragment"), [
    pytest.param(lambda s, w: ["export", "--policy", s / "teacher.pt", "--onnx", s / "teacher.pt"],
                 "is one of this command's inputs", id="export-onnx-onto-its-checkpoint"),
    pytest.param(lambda s, w: ["export", "--policy", s / "teacher.pt", "--onnx", w / "folder"],
                 "is a folder", id="export-onnx-folder"),
    pytest.param(lambda s, w: ["export", "--policy", s / "teacher.pt", "--onnx", w / "notes.txt" / "t.onnx"],
                 "notes.txt is a file, not a folder", id="export-onnx-under-a-file"),
    pytest.param(lambda s, w: ["motion", "build", "--source", "builtin", "--out", w / "folder"],
                 "is a folder", id="motion-build-out-folder"),
    pytest.param(lambda s, w: ["motion", "build", "--source", "builtin", "--out", w / "notes.txt" / "lib.npz"],
                 "notes.txt is a file, not a folder", id="motion-build-out-under-a-file"),
    pytest.param(lambda s, w: ["eval", s / "tiny.toml", "--policy", "test:stand", "--motions", s / "tiny.npz",
                               "--out", w / "notes.txt" / "result"],
                 f"--out {'{w}'}", id="eval-out-under-a-file"),
    pytest.param(lambda s, w: ["tsne", "--policy", s / "student.pt", "--out", w / "notes.txt" / "t.png"],
                 "notes.txt is a file, not a folder", id="tsne-out-under-a-file"),
    pytest.param(lambda s, w: ["train", "teacher", "--out", w / "notes.txt" / "run", "--iterations", "1"],
                 "notes.txt is a file, not a folder", id="train-teacher-out-under-a-file"),
])
def test_bad_outputs_are_refused_before_any_work(argv_of, fragment, shared, work) -> None:
    """Each is refused at once and writes nothing: no DIR.tmp beside a folder given as --out, no
    partial file, the checkpoint and the user's files byte-identical."""
    _refused_unchanged(argv_of, shared, work, fragment.replace("{w}", str(work)))


def test_the_output_folder_message_names_the_folder_given(shared, work) -> None:
    """It used to name a made-up file inside it (``--out DIR/x``)."""
    run = lwbc("eval", shared / "tiny.toml", "--policy", "test:stand", "--motions", shared / "tiny.npz",
               "--out", work / "notes.txt" / "result", cwd=work)
    assert_refused(run, f"--out {work / 'notes.txt' / 'result'}: cannot write there, {work / 'notes.txt'} is a file")


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders, so nothing is unwritable")
@pytest.mark.parametrize("argv_of", [
    lambda s, w, d: ["motion", "build", "--source", "builtin", "--out", d / "lib.npz"],
    lambda s, w, d: ["export", "--policy", s / "teacher.pt", "--onnx", d / "t.onnx"],
    lambda s, w, d: ["eval", s / "tiny.toml", "--policy", "test:stand", "--motions", s / "tiny.npz", "--out", d / "r"],
    lambda s, w, d: ["tsne", "--policy", s / "student.pt", "--out", d / "t.png"],
    lambda s, w, d: ["train", "teacher", "--out", d / "run", "--iterations", "1"],
])
def test_unwritable_outputs_are_refused(argv_of, shared, work) -> None:
    locked = work / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        _refused_unchanged(lambda s, w: argv_of(s, w, locked), shared, work, "permission denied")
    finally:
        locked.chmod(0o700)


# -- values that crashed or hung --------------------------------------------------------------------------

def test_eval_on_a_zero_byte_motion_library(shared, work) -> None:
    """It raised EOFError."""
    _refused_unchanged(lambda s, w: ["eval", s / "tiny.toml", "--policy", "test:stand", "--motions", s / "empty.npz",
                                     "--out", w / "result"], shared, work, "not a numpy .npz archive")


def test_run_with_a_plan_line_of_1e9_seconds(shared, work) -> None:
    """It raised MemoryError; now the plan is refused before the policy loads."""
    (work / "huge.txt").write_text("walk: 1e9\n")
    _refused_unchanged(lambda s, w: ["run", "--policy", "cvae", w / "huge.txt", "--out", w / "huge.mcap"],
                       shared, work, "huge.txt:1: duration (s) = 1e+09 is above lwbc's limit of 3600")


# -- accepted when it should not have been ----------------------------------------------------------------

@pytest.fixture(scope="session")
def results(shared: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, object]:
    """The tiny suite evaluated on two different motion libraries (human output kept)."""
    root = tmp_path_factory.mktemp("regression-results")
    runs = {name: lwbc("eval", shared / "tiny.toml", "--policy", "test:reference", "--motions", shared / lib,
                       "--out", root / name, cwd=root) for name, lib in (("a", "tiny.npz"), ("b", "other.npz"))}
    for run in runs.values():
        assert run.code == 0, run.err[-2000:]
    return {"root": root, "runs": runs}


def test_compare_refuses_results_made_on_different_motion_libraries(results) -> None:
    """It exited 0 with a table of NaN."""
    root = results["root"]
    before = snapshot(root)
    assert_refused(lwbc("compare", root / "a", root / "b", cwd=root), "different motion libraries")
    assert snapshot(root) == before


def test_train_teacher_resume_on_an_empty_folder(shared, work) -> None:
    """It silently started from scratch; then it refused only after building the trainer (rsl-rl's
    model printout on stdout, ~10 s)."""
    _refused_unchanged(lambda s, w: ["train", "teacher", "--out", w / "folder", "--resume", "--iterations", "1"],
                       shared, work, "--resume:", "holds no training state")


# -- late or misleading errors ----------------------------------------------------------------------------

def test_a_bad_expected_clip_of_a_generalization_suite_fails_first(shared, work) -> None:
    """It ran 26 s of tracking first; now it fails before the (shipped, slow to load) student loads,
    naming the clip, its command, the nearest valid name and the valid clips."""
    (work / "unseen.toml").write_text(GENERALIZATION_SUITE)
    _refused_unchanged(lambda s, w: ["eval", w / "unseen.toml", "--policy", "cvae", "--motions", s / "tiny.npz",
                                     "--out", w / "result"], shared, work,
                       "expected clip 'walk_forwrd' (command 'walk slowly'; did you mean 'walk_forward'?)",
                       "valid clips: walk_forward, sway")


@pytest.mark.parametrize("extra", [["--text-rate", "0"], ["--out", "plan.txt"]], ids=["text-rate-0", "out-plan"])
def test_run_checks_its_options_before_loading_the_policy(extra, shared, work) -> None:
    """It spent ~5 s loading the student first (the shipped CVAE and its text encoder)."""
    _refused_unchanged(lambda s, w: ["run", "--policy", "cvae", w / "plan.txt", *extra], shared, work,
                       "--text-rate must divide" if extra[0] == "--text-rate" else "is one of this command's inputs")


def test_the_clip_error_names_only_options_that_exist(shared, work) -> None:
    """It named --clip-weights and --text-encoder, which lwbc does not have; now also before torch loads."""
    env = {"LWBC_CLIP_WEIGHTS": "", "HF_HUB_CACHE": str(work / "no-cache")}
    before = snapshot(shared, work)
    run = lwbc("train", "student", "--teacher", shared / "teacher.pt", "--encoder", "clip", "--out", work / "s",
               "--iterations", "1", cwd=work, env=env)
    assert_refused(run, "CLIP text encoder weights not found", "LWBC_CLIP_WEIGHTS=PATH", "--encoder minilm")
    assert "--clip-weights" not in run.err and "--text-encoder" not in run.err
    assert snapshot(shared, work) == before


def test_init_from_a_student_checkpoint(shared, work) -> None:
    """It said "version None" (and, later, refused only after building the trainer and creating --out)."""
    _refused_unchanged(lambda s, w: ["train", "teacher", "--out", w / "new-run", "--init-from", s / "student.pt"],
                       shared, work, "not a teacher training state (a policy checkpoint)")
    assert not (work / "new-run").exists()


def test_torch_errors_give_their_reason_whole(shared, work) -> None:
    """torch's weights-only refusal was cut after 200 characters of advice, before its reason.
    (Reading a checkpoint needs torch, whose import alone takes over 2 s of CPU here: no time limit.)"""
    before = snapshot(shared, work)
    run = lwbc("export", "--policy", shared / "foreign.pt", "--onnx", work / "p.onnx", cwd=work)
    assert_refused(run, "foreign.pt: not an lwbc checkpoint (torch could not read it: Unsupported global: "
                        "GLOBAL datetime.datetime was not an allowed global by default)", cpu_limit_s=None)
    assert snapshot(shared, work) == before


def test_motion_build_says_each_failure_once(shared, work) -> None:
    """It printed a progress-bar stub, 'skipped X', then the same text again as the error."""
    (work / "bvh" / "other.bvh").write_text("garbage\n")
    _refused_unchanged(lambda s, w: ["motion", "build", "--source", "bvh", w / "bvh", "--out", w / "lib.npz"],
                       shared, work, "nothing to build from", "clip.bvh:2: no MOTION section", "other.bvh:1:")
    run = lwbc("motion", "build", "--source", "bvh", work / "bvh", "--out", work / "lib.npz", cwd=work)
    assert run.err.count("clip.bvh") == 1 and run.err.count("other.bvh") == 1 and "\r" not in run.err


# -- noise ------------------------------------------------------------------------------------------------

def test_eval_without_json_prints_a_short_summary(results) -> None:
    """It printed 31 KB of JSON; now a short table of the headline metrics and where the results are."""
    run = results["runs"]["a"]
    out_dir = results["root"] / "a"
    summary = json.loads((out_dir / "summary.json").read_text())
    success = summary["aggregates"]["test:reference"]["overall"]["success"]["mean"]
    assert len(run.out) < 2000 and not run.out.lstrip().startswith("{")
    lines = run.out.splitlines()
    assert lines[0].startswith("suite tiny, 1 policy: headline metrics")
    assert any(line.split()[:3] == ["tracking", "success", f"{100 * success:.1f}"] for line in lines)
    assert f"results: {out_dir} (metrics.csv, summary.json)" in run.out
    assert f"report: {out_dir / 'report.md'}" in run.out


def test_run_shows_progress_and_writes_its_recording(shared, work) -> None:
    """It showed nothing while a plan ran; now one line when each command starts (and every 10 s)."""
    (work / "plan.txt").write_text("walk forward: 0.4\nwave the right hand: 0.4\n")
    run = lwbc("run", "--policy", shared / "student.pt", work / "plan.txt", "--out", work / "plan.mcap",
               "--no-randomization", cwd=work)
    assert run.code == 0, run.err[-2000:]
    progress = [line for line in run.err.splitlines() if line.startswith("run ")]
    assert progress and progress[0] == "run 0.0/0.8 s: command 1/2 'walk forward'"
    assert (work / "plan.mcap").read_bytes().startswith(b"\x89MCAP")
    assert not list(work.glob(".*.tmp"))  # written atomically: nothing left beside it
