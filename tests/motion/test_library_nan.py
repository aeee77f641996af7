"""A motion library holding NaN or inf is one clear error at load (it used to fail later, in eval)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from lwbc import cli
from lwbc.errors import LwbcError
from lwbc.motion.library import MotionLibrary, load_motion_library
from lwbc.robot.joints import JOINT_NAMES_27, KEYPOINT_NAMES


def test_nan_joints_and_empty_files_are_refused(tiny_clips, tmp_path, capsys) -> None:
    """NaN joint angles name the array; a 0-byte .npz is 'not an .npz archive'; motion info exits 2."""
    clip = tiny_clips[0]
    joints = np.array(clip.joint_pos, copy=True)
    joints[3, 5] = np.nan
    lib = MotionLibrary(num_dof=27, joint_names=JOINT_NAMES_27, keypoint_names=KEYPOINT_NAMES, fps=50.0,
                        clips=(dataclasses.replace(clip, joint_pos=joints),), build_config={})
    path = lib.save(tmp_path / "nan.npz")
    with pytest.raises(LwbcError, match="'joint_pos' holds 1 NaN"):
        load_motion_library(path)
    empty = tmp_path / "empty.npz"
    empty.write_bytes(b"")
    with pytest.raises(LwbcError, match="not a numpy .npz archive"):
        load_motion_library(empty)
    assert cli.main(["motion", "info", str(path)]) == 2
    assert capsys.readouterr().err.count("\n") == 1
