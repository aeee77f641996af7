"""`clip_start_share`: the share of training episodes that begin at their clip's first frame."""

from __future__ import annotations

import numpy as np
import pytest
from clipfactory import make_clip

from lwbc.errors import LwbcError
from lwbc.tasks.tracking import TrackingTask, make_task_cfg


@pytest.fixture(scope="module")
def clips() -> list:
    """One 6 s clip: uniform phases land in its first half second one time in ten."""
    return [make_clip("wave", "easy", 6.0, 0.3, 0.0)]


def _start_phases(clips: list, share: float, resets: int = 20) -> np.ndarray:
    task = TrackingTask(make_task_cfg(num_envs=16, seed=3, randomize=False, clip_start_share=share), clips)
    ids = np.arange(task.num_envs)
    phases = []
    for _ in range(resets):
        task.reset(ids)
        phases.append(task.time_s.copy())
    task.sim.close()
    return np.concatenate(phases)


def test_share_of_resets_start_at_the_first_frame(clips: list) -> None:
    """0: phases spread over the clip (almost none at 0); 0.5: about half exactly at 0; 1: all at 0."""
    off, half, all_start = (_start_phases(clips, s) for s in (0.0, 0.5, 1.0))
    assert np.mean(off == 0.0) == 0.0 and off.max() > 3.0
    assert 0.4 < np.mean(half == 0.0) < 0.6 and half.max() > 3.0
    assert np.all(all_start == 0.0)


def test_given_phases_are_kept(clips: list) -> None:
    """Evaluation's explicit phases are not redrawn."""
    task = TrackingTask(make_task_cfg(num_envs=2, seed=0, randomize=False, clip_start_share=1.0), clips)
    task.reset(np.arange(2), clip=np.zeros(2, np.int64), time_s=np.array([1.5, 2.5]))
    assert task.time_s.tolist() == [1.5, 2.5]
    task.sim.close()


@pytest.mark.parametrize("share", [-0.1, 1.5])
def test_a_share_outside_zero_one_is_refused(share: float) -> None:
    """One clear error naming the setting."""
    with pytest.raises(LwbcError, match="clip_start_share must be within"):
        make_task_cfg(num_envs=1, clip_start_share=share)
