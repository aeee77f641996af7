"""The motion library file: round trip, versioning, bad files, and no MuJoCo at load time."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from lwbc.errors import LwbcError
from lwbc.motion.library import FORMAT_VERSION, MotionClip, MotionLibrary, load_motion_library

JOINTS = tuple(f"joint_{i}" for i in range(27))
KEYPOINTS = ("torso", "left_elbow", "right_elbow", "left_hand", "right_hand", "left_foot", "right_foot")


def make_clip(name: str, num: int, seed: int) -> MotionClip:
    rng = np.random.default_rng(seed)
    quat = rng.normal(size=(num, 4))
    return MotionClip(
        name=name, captions=(f"a person does {name}", "another caption"), difficulty="easy", fps=50.0,
        root_pos_w=rng.normal(size=(num, 3)), root_quat_wxyz=quat / np.linalg.norm(quat, axis=1, keepdims=True),
        root_lin_vel_w=rng.normal(size=(num, 3)), root_ang_vel_w=rng.normal(size=(num, 3)),
        joint_pos=rng.normal(size=(num, 27)), joint_vel=rng.normal(size=(num, 27)),
        keypoint_pos_w=rng.normal(size=(num, 7, 3)), keypoint_pos_b=rng.normal(size=(num, 7, 3)),
        source={"loader": "test", "file": f"{name}.bvh", "first_frame": 1},
        stats={"mean_keypoint_err_m": 0.01 * seed, "joint_limit_violations": 0},
    )


def make_library() -> MotionLibrary:
    return MotionLibrary(num_dof=27, joint_names=JOINTS, keypoint_names=KEYPOINTS, fps=50.0,
                         clips=(make_clip("walk", 12, 1), make_clip("wave", 7, 2)),
                         build_config={"retarget": {"w_smooth": 0.02}, "source": "test"})


def test_library_round_trips(tmp_path: Path) -> None:
    """Everything written must load back identical (arrays at float32), metadata included."""
    lib = make_library()
    path = lib.save(tmp_path / "lib.npz")
    back = MotionLibrary.load(path)
    assert back.format_version == FORMAT_VERSION
    assert (back.num_dof, back.joint_names, back.keypoint_names, back.fps) == (27, JOINTS, KEYPOINTS, 50.0)
    assert back.build_config == lib.build_config and back.names == ("walk", "wave")
    for a, b in zip(lib.clips, back.clips):
        assert (a.name, a.captions, a.difficulty, a.source, a.stats) == (b.name, b.captions, b.difficulty,
                                                                         b.source, b.stats)
        for key in ("root_pos_w", "root_quat_wxyz", "joint_pos", "joint_vel", "keypoint_pos_w",
                    "keypoint_pos_b", "root_lin_vel_w", "root_ang_vel_w"):
            assert np.array_equal(getattr(a, key).astype(np.float32), getattr(b, key)), key


def test_file_loads_without_pickle(tmp_path: Path) -> None:
    """The file must be plain arrays: numpy's pickle-free loader reads every entry."""
    path = make_library().save(tmp_path / "lib.npz")
    with np.load(path, allow_pickle=False) as data:
        header = json.loads(str(data["header"][()]))
        assert all(data[k].dtype != object for k in data.files)
    assert header["format_version"] == FORMAT_VERSION and header["robot"]["num_dof"] == 27


def rewrite_header(path: Path, **changes: object) -> None:
    with np.load(path, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    header = json.loads(str(arrays["header"][()]))
    header.update(changes)
    arrays["header"] = np.array(json.dumps(header))
    np.savez(path, **arrays)


def test_other_format_version_names_both_versions(tmp_path: Path) -> None:
    """A library of another format version must fail with a message naming its and our version."""
    path = make_library().save(tmp_path / "lib.npz")
    rewrite_header(path, format_version=FORMAT_VERSION + 6)
    with pytest.raises(LwbcError, match=rf"format_version {FORMAT_VERSION + 6}.*format_version {FORMAT_VERSION}"):
        load_motion_library(path)
    rewrite_header(path, format_version=0)
    with pytest.raises(LwbcError) as caught:
        load_motion_library(path)
    assert "\n" not in str(caught.value) and "format_version 0 is not supported" in str(caught.value)


def test_writer_writes_version_2_with_keypoint_pos_arrays(tmp_path: Path) -> None:
    """Today's files are format_version 2 and store the keypoints as keypoint_pos_w / keypoint_pos_b."""
    path = make_library().save(tmp_path / "lib.npz")
    with np.load(path, allow_pickle=False) as data:
        header, names = json.loads(str(data["header"][()])), set(data.files)
    assert FORMAT_VERSION == 2 and header["format_version"] == 2
    assert {"keypoint_pos_w", "keypoint_pos_b"} <= names and not names & {"keypoints_pos_w", "keypoints_pos_b"}


def write_version_1(library: MotionLibrary, path: Path) -> None:
    """``library`` as a format_version 1 file: the keypoint arrays under their old names."""
    library.save(path)
    with np.load(path, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    for name in ("keypoint_pos_w", "keypoint_pos_b"):
        arrays[name.replace("keypoint_", "keypoints_")] = arrays.pop(name)
    header = json.loads(str(arrays["header"][()]))
    header["format_version"] = 1
    arrays["header"] = np.array(json.dumps(header))
    np.savez(path, **arrays)


def test_version_1_file_loads_with_identical_arrays(tmp_path: Path) -> None:
    """A library written before the keypoint arrays were renamed must load with the same arrays."""
    lib = make_library()
    current = MotionLibrary.load(lib.save(tmp_path / "v2.npz"))
    write_version_1(lib, tmp_path / "v1.npz")
    with np.load(tmp_path / "v1.npz", allow_pickle=False) as data:
        assert "keypoints_pos_w" in data.files and "keypoint_pos_w" not in data.files
    old = load_motion_library(tmp_path / "v1.npz")
    assert old.format_version == 1 and old.names == current.names
    for a, b in zip(current.clips, old.clips):
        assert (a.name, a.captions, a.source, a.stats, a.check) == (b.name, b.captions, b.source, b.stats, b.check)
        for key in ("root_pos_w", "root_quat_wxyz", "root_lin_vel_w", "root_ang_vel_w", "joint_pos", "joint_vel",
                    "keypoint_pos_w", "keypoint_pos_b"):
            assert getattr(b, key).dtype == getattr(a, key).dtype and np.array_equal(getattr(a, key), getattr(b, key)), key


def test_version_1_file_missing_an_old_array_names_it(tmp_path: Path) -> None:
    """A damaged version 1 file must name the array it lacks by the name version 1 uses."""
    write_version_1(make_library(), tmp_path / "v1.npz")
    with np.load(tmp_path / "v1.npz", allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files if k != "keypoints_pos_b"}
    np.savez(tmp_path / "v1.npz", **arrays)
    with pytest.raises(LwbcError, match="missing arrays: keypoints_pos_b"):
        load_motion_library(tmp_path / "v1.npz")


@pytest.mark.parametrize("kind", ["text", "npz_without_header", "npy", "other_kind"])
def test_files_that_are_not_libraries_are_rejected(tmp_path: Path, kind: str) -> None:
    """Any other file must fail with 'not an lwbc motion library' naming the file, never a traceback."""
    path = tmp_path / f"thing_{kind}.npz"
    if kind == "text":
        path.write_text("hello\n")
    elif kind == "npz_without_header":
        np.savez(path, a=np.zeros(3))
    elif kind == "npy":
        with open(path, "wb") as handle:
            np.save(handle, np.zeros(3))
    else:
        make_library().save(path)
        rewrite_header(path, kind="checkpoint")
    with pytest.raises(LwbcError, match=rf"{path.name}: not an lwbc motion library"):
        load_motion_library(path)


def test_missing_file_is_a_clear_error(tmp_path: Path) -> None:
    """A wrong path must say the file does not exist."""
    with pytest.raises(LwbcError, match="no such motion library"):
        load_motion_library(tmp_path / "nope.npz")


def test_unknown_clip_lists_the_valid_names() -> None:
    """Asking for a clip that is not there must list the clips that are."""
    with pytest.raises(LwbcError, match="valid: walk, wave"):
        make_library().clip("jump")


def test_inconsistent_clips_are_refused() -> None:
    """Duplicate names or arrays of the wrong width must not make it into a library."""
    with pytest.raises(LwbcError, match="duplicate clip names: walk"):
        MotionLibrary(num_dof=27, joint_names=JOINTS, keypoint_names=KEYPOINTS, fps=50.0,
                      clips=(make_clip("walk", 5, 1), make_clip("walk", 6, 2)))
    with pytest.raises(LwbcError, match="joint_pos has shape"):
        MotionLibrary(num_dof=29, joint_names=JOINTS + ("a", "b"), keypoint_names=KEYPOINTS, fps=50.0,
                      clips=(make_clip("walk", 5, 1),))


def test_loading_needs_neither_mujoco_nor_the_solver(tmp_path: Path) -> None:
    """Training and evaluation read libraries with numpy alone (no MuJoCo, no retargeting code)."""
    path = make_library().save(tmp_path / "lib.npz")
    code = ("import sys; from lwbc.motion.library import load_motion_library; "
            f"lib = load_motion_library({str(path)!r}); "
            "bad = [m for m in ('mujoco', 'lwbc.motion.retarget', 'lwbc.motion.retarget_problem', 'scipy') if m in sys.modules]; "
            "print(len(lib), bad)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "2 []"
