"""Where a run folder keeps its training states: ``checkpoints/train_NNNNNN.pt`` and a
``checkpoints/latest.txt`` marker naming the newest (written by the teacher and student trainers)."""

from __future__ import annotations

from pathlib import Path

LATEST_MARKER = "latest.txt"


def latest_state(run_dir: str | Path) -> Path | None:
    """The newest training state of a run folder, or None when the folder holds no run."""
    marker = Path(run_dir) / "checkpoints" / LATEST_MARKER
    if not marker.is_file():
        return None
    return marker.parent / marker.read_text().strip()
