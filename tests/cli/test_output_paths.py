"""Output-path guard: no output may overwrite an input or an unrelated file (regression examples)."""

from __future__ import annotations

import os

import pytest

from lwbc import cli
from lwbc.errors import LwbcError
from lwbc.outputs import atomic_output, check_output_dir, check_output_file


def test_an_output_naming_an_input_is_refused_however_it_is_spelt(tmp_path) -> None:
    """The same file through a relative path or a symlink is still the input."""
    plan = tmp_path / "plan.mcap"
    plan.write_bytes(b"\x89MCAP0\r\n")
    link = tmp_path / "link.mcap"
    link.symlink_to(plan)
    for spelling in (plan, tmp_path / "." / "plan.mcap", link):
        with pytest.raises(LwbcError, match="one of this command's inputs"):
            check_output_file(spelling, "--out", (".mcap",), inputs=[str(plan)])


def test_an_unrelated_existing_file_is_not_replaced(tmp_path) -> None:
    """A text file named like a PNG, a folder, a path under a file and a wrong suffix are refused."""
    fake = tmp_path / "notes.png"
    fake.write_text("my notes")
    with pytest.raises(LwbcError, match="not a .png file written by lwbc"):
        check_output_file(fake, "--out", (".png",))
    with pytest.raises(LwbcError, match="is a folder"):
        check_output_file(tmp_path, "--out", (".png",))
    with pytest.raises(LwbcError, match="is a file, not a folder"):
        check_output_file(fake / "x.png", "--out", (".png",))
    with pytest.raises(LwbcError, match="ending in .mcap"):
        check_output_file(tmp_path / "run.txt", "--out", (".mcap",))
    real = tmp_path / "old.png"
    real.write_bytes(b"\x89PNG\r\n\x1a\n....")
    assert check_output_file(real, "--out", (".png",)) == real  # lwbc's own kind may be replaced


@pytest.mark.skipif(os.geteuid() == 0, reason="root can write into read-only folders")
def test_an_unwritable_parent_is_reported(tmp_path) -> None:
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    with pytest.raises(LwbcError, match="permission denied"):
        check_output_file(locked / "a.png", "--out", (".png",))


def test_folder_outputs_refuse_files_and_inputs(tmp_path) -> None:
    """A file where a folder is wanted, and a folder that is an input, are refused."""
    f = tmp_path / "teacher.pt"
    f.write_bytes(b"PK\x03\x04")
    with pytest.raises(LwbcError, match="is a file; give a folder"):
        check_output_dir(f, "--out")
    with pytest.raises(LwbcError, match="one of this command's inputs"):
        check_output_dir(tmp_path, "--out", inputs=[str(tmp_path)])


def test_atomic_output_leaves_nothing_behind_on_failure(tmp_path) -> None:
    """A failed write keeps the old file and removes the temporary one; a good write replaces it."""
    target = tmp_path / "a.png"
    target.write_bytes(b"old")
    with pytest.raises(RuntimeError):
        with atomic_output(target) as tmp:
            tmp.write_bytes(b"half")
            raise RuntimeError("disk full")
    assert target.read_bytes() == b"old" and list(tmp_path.iterdir()) == [target]
    with atomic_output(target) as tmp:
        tmp.write_bytes(b"new")
    assert target.read_bytes() == b"new" and list(tmp_path.iterdir()) == [target]


@pytest.mark.parametrize("argv_of", [
    lambda d: ["run", "--policy", "test:stand", str(d / "plan.txt"), "--out", str(d / "plan.txt")],
    lambda d: ["run", "--policy", str(d / "ckpt.pt"), str(d / "plan.txt"), "--out", str(d / "ckpt.pt")],
    lambda d: ["run", "--policy", "cvae", str(d / "plan.txt"), "--text-rate", "0"],
    lambda d: ["tsne", "--policy", "cvae", "--out", str(d)],
    lambda d: ["train", "teacher", "--out", str(d / "plan.txt"), "--iterations", "1"],
    lambda d: ["eval", "smoke", "--policy", "test:stand", "--out", str(d / "plan.txt")],
])
def test_commands_refuse_bad_outputs_before_any_work(argv_of, tmp_path, capsys) -> None:
    """Each of these is one error line, status 2, and the files are unchanged."""
    (tmp_path / "plan.txt").write_text("walk forward: 1\n")
    (tmp_path / "ckpt.pt").write_bytes(b"PK\x03\x04 not really")
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    code = cli.main(argv_of(tmp_path))
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("lwbc: error: ") and err.count("\n") == 1, err
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before


@pytest.mark.parametrize("argv_of", [
    lambda d: ["export", "--policy", "cvae", "--onnx", str(d / "plan.txt")],
    lambda d: ["motion", "build", "--source", "builtin", "--out", str(d / "plan.txt")],
    lambda d: ["motion", "build", "--source", "bvh", str(d), "--out", str(d / "clip.bvh")],
    lambda d: ["motion", "build", "--source", "bvh", str(d), "--out", str(d / "lib.npz"), "--fps", "inf"],
])
def test_export_and_motion_build_refuse_bad_outputs(argv_of, tmp_path, capsys) -> None:
    """export --onnx onto an unrelated file, motion build --out onto a source clip or a text file,
    and --fps inf are one error line each; no file changes and no DIR.tmp is left behind."""
    (tmp_path / "plan.txt").write_text("keep me\n")
    (tmp_path / "clip.bvh").write_text("HIERARCHY\n")
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    code = cli.main(argv_of(tmp_path))
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("lwbc: error: ") and err.count("\n") == 1, err
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before
