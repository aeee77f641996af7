"""Filmstrips: a few frames of each recorded rollout side by side, one row per rollout, in one PNG.

A report shows what a policy did on a clip faster with a strip of frames than with a video: each
row is one MCAP rollout (from ``lwbc eval`` with ``[recording] mcap = true`` or ``lwbc run``),
``frames`` frames evenly spaced from its first to its last control step, rendered offscreen with
the replay renderer (:mod:`lwbc.analysis.replay`: the ``track`` camera, the reference keypoints
as green spheres when the rollout has a reference). The row's label is its clip (or first
command) and how it ended: ``ok`` or the failure reason and time recorded in the file's episode
summary; each frame is titled with its time.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from lwbc.errors import LwbcError

MAX_ROWS = 16
"""More rollouts than this in one strip are refused (the figure would be unreadable)."""
MAX_FRAMES = 12
"""Frames per row at most."""


def frame_steps(num_steps: int, frames: int) -> np.ndarray:
    """``frames`` control steps evenly spaced over ``num_steps``, first and last included (fewer when short)."""
    if frames < 1 or num_steps < 1:
        raise LwbcError(f"a filmstrip needs at least one frame and one step, got {frames} frames, {num_steps} steps")
    return np.unique(np.round(np.linspace(0, num_steps - 1, min(frames, num_steps))).astype(np.int64))


def row_label(rollout: Any) -> str:
    """Clip or first command of a rollout, and how it ended (from its ``episode`` / ``lwbc`` records)."""
    head = rollout.records.get("lwbc", {})
    name = head.get("clip") or (rollout.commands[0]["text"] if rollout.commands else rollout.path.stem)
    ending = ""
    episode = rollout.records.get("summary")
    if episode:
        reason = episode.get("failure_reason", "")
        steps = episode.get("steps")
        if reason:
            at = f" at {int(steps) * rollout.dt_s:.1f} s" if steps not in (None, "") else ""
            ending = f"{reason}{at}"
        elif "terminated" in episode:
            ending = "ok"
    return f"{name}\n{ending}" if ending else str(name)


def render_frames(rollout: Any, steps: np.ndarray, width: int, height: int, camera: str = "track") -> list[np.ndarray]:
    """(height, width, 3) images of the rollout at ``steps`` (the replay renderer)."""
    import mujoco

    from lwbc.analysis.replay import (
        _add_reference_markers,
        _renderer,
        build_replay_model,
    )

    model = build_replay_model(rollout)
    data = mujoco.MjData(model)
    renderer = _renderer(model, width, height)
    images = []
    try:
        for step in steps:
            data.qpos[:] = rollout.qpos[int(step)]
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, camera=camera)
            if rollout.reference_keypoint_pos_w is not None:
                _add_reference_markers(renderer.scene, rollout.reference_keypoint_pos_w[int(step)])
            images.append(renderer.render().copy())
    finally:
        renderer.close()
    return images


def render_filmstrip(paths: list[str | os.PathLike[str]], out: str | os.PathLike[str], frames: int = 5,
                     width: int = 320, height: int = 240) -> dict[str, Any]:
    """Write the filmstrip of the rollouts at ``paths`` to ``out`` (a ``.png``); returns what was drawn."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from lwbc.eval.recording import read_rollout
    from lwbc.outputs import atomic_output

    out = Path(out)
    if out.suffix.lower() != ".png":
        raise LwbcError(f"{out}: a filmstrip is written as a .png file")
    if not paths or len(paths) > MAX_ROWS:
        raise LwbcError(f"a filmstrip takes 1 to {MAX_ROWS} rollouts, got {len(paths)}")
    if not 1 <= frames <= MAX_FRAMES or min(width, height) < 16:
        raise LwbcError(f"frames must be 1..{MAX_FRAMES} and width/height >= 16, got {frames}, {width}x{height}")
    rollouts = [read_rollout(p) for p in paths]  # every file read (and refused) before anything renders
    fig, axes = plt.subplots(len(rollouts), frames, figsize=(frames * width / 100, len(rollouts) * height / 100 + 0.3),
                             squeeze=False, dpi=100)
    rows = []
    for r, rollout in enumerate(rollouts):
        steps = frame_steps(len(rollout.time_s), frames)
        images = render_frames(rollout, steps, width, height)
        for c in range(frames):
            ax = axes[r][c]
            ax.set_xticks([]), ax.set_yticks([])
            if c < len(images):
                ax.imshow(images[c])
                ax.set_title(f"{float(rollout.time_s[steps[c]]):.1f} s", fontsize=8)
            else:
                ax.axis("off")
        axes[r][0].set_ylabel(row_label(rollout), fontsize=8)
        rows.append({"path": str(rollout.path), "label": row_label(rollout), "frames": len(images)})
    fig.tight_layout()
    with atomic_output(out) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
    return {"out": str(out), "rows": rows, "frames_per_row": frames, "width": width, "height": height}


__all__ = ["MAX_FRAMES", "MAX_ROWS", "frame_steps", "render_filmstrip", "render_frames", "row_label"]
