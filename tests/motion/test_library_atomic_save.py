"""A motion library write that fails leaves the old file as it was and no temporary file beside it."""

from __future__ import annotations

import numpy as np
import pytest
from clipfactory import make_clip

from lwbc.motion.library import MotionLibrary, load_motion_library
from lwbc.robot.joints import JOINT_NAMES_27, KEYPOINT_NAMES


def test_failed_save_keeps_the_old_file_and_leaves_nothing_behind(tmp_path, monkeypatch) -> None:
    """np.savez raising half-way (a full disk) must not replace the file or leave a .tmp."""
    lib = MotionLibrary(num_dof=27, joint_names=tuple(JOINT_NAMES_27), keypoint_names=tuple(KEYPOINT_NAMES),
                        fps=50.0, clips=(make_clip("a", "easy", 0.5, 0.0, 0.0),))
    path = lib.save(tmp_path / "lib.npz")
    before = path.read_bytes()

    def full_disk(handle, **arrays):  # type: ignore[no-untyped-def]
        handle.write(b"PK\x03\x04 partial")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(np, "savez", full_disk)
    with pytest.raises(OSError):
        lib.save(path)
    assert path.read_bytes() == before and sorted(p.name for p in tmp_path.iterdir()) == ["lib.npz"]
    monkeypatch.undo()
    assert load_motion_library(path).clips[0].name == "a"
