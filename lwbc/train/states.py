"""Where a run folder keeps its training states: ``checkpoints/train_NNNNNN.pt`` and a
``checkpoints/latest.txt`` marker naming the newest. The teacher and student trainers write them
here (:func:`write_state`: atomic, then the marker, then the oldest beyond ``keep`` removed)."""

from __future__ import annotations

import json
import os
import zipfile
import zlib
from pathlib import Path
from typing import Any

from lwbc.errors import LwbcError

LATEST_MARKER = "latest.txt"

HISTORY_KEY = "history_zjson"
"""Where a version-2 training state keeps its per-iteration log: zlib-compressed JSON as a uint8
tensor. A long run logs about 1.8 kB of JSON per iteration, which as plain text made the log the
largest and only growing part of the state (8.2 MB of 19.8 MB after 4,650 iterations); compressed
it is about a fifth of that, and it stays lossless (a resumed run carries the exact log)."""
LEGACY_HISTORY_KEY = "history_json"
"""Version 1 kept the log as plain JSON text."""


def pack_history(rows: list[dict[str, Any]]) -> Any:
    """The per-iteration log as a version-2 state stores it (:data:`HISTORY_KEY`)."""
    import torch

    packed = zlib.compress(json.dumps(rows).encode(), 6)
    return torch.frombuffer(bytearray(packed), dtype=torch.uint8)


def unpack_history(state: dict[str, Any]) -> list[dict[str, Any]]:
    """The per-iteration log of a training state of either version."""
    if HISTORY_KEY in state:
        return json.loads(zlib.decompress(state[HISTORY_KEY].numpy().tobytes()).decode())
    return json.loads(state[LEGACY_HISTORY_KEY])


def state_path(run_dir: str | Path, iteration: int) -> Path:
    """Where the training state of an iteration is written."""
    return Path(run_dir) / "checkpoints" / f"train_{iteration:06d}.pt"


def write_state(path: Path, state: dict[str, Any], keep: int) -> Path:
    """Write ``state`` (tensors and JSON strings: ``torch.load(weights_only=True)`` reads it) to
    ``path`` atomically (a temporary file beside it replaces it), point the latest marker at it
    and remove all but the newest ``keep`` states of the folder."""
    import torch

    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    torch.save(state, tmp)
    os.replace(tmp, path)
    (path.parent / LATEST_MARKER).write_text(path.name + "\n")
    for old in sorted(path.parent.glob("train_*.pt"))[:-keep]:
        old.unlink()
    return path


def latest_state(run_dir: str | Path) -> Path | None:
    """The newest training state of a run folder, or None when the folder holds no run."""
    marker = Path(run_dir) / "checkpoints" / LATEST_MARKER
    if not marker.is_file():
        return None
    return marker.parent / marker.read_text().strip()


TEACHER_STATE_MARKER = b"lwbc-teacher-train"
"""The ``format`` string every teacher training state pickles (:mod:`lwbc.train.teacher`)."""
POLICY_MARKER = b"lwbc_meta_json"
"""The key every policy checkpoint pickles (:mod:`lwbc.policies.checkpoint`)."""


def check_run_folder(out: str | Path, resume: bool) -> None:
    """Before anything loads: ``--resume`` needs a training state in ``out``, a new run needs none."""
    latest = latest_state(out)
    if resume and latest is None:
        raise LwbcError(f"--resume: {out} holds no training state (no checkpoints/{LATEST_MARKER}); "
                        "leave out --resume to start a new run there")
    if not resume and latest is not None:
        raise LwbcError(f"{out} already holds a run (latest {latest.name}); pass --resume or a new --out")


def resolve_init_from(init_from: str | Path) -> Path:
    """The training state ``--init-from`` names (a run folder's newest, or the file itself), checked
    without loading torch: a policy checkpoint is refused by the key its archive holds."""
    source = Path(init_from)
    if source.is_dir():
        newest = latest_state(source)
        if newest is None:
            raise LwbcError(f"--init-from {source}: no training state in it (no checkpoints/{LATEST_MARKER})")
        source = newest
    if not source.is_file():
        raise LwbcError(f"--init-from {source}: no such training state")
    pickled = _pickle_bytes(source)
    # strings are pickled verbatim, so the markers are found without unpickling (the full check
    # of the state still happens when it is loaded)
    if pickled is not None and TEACHER_STATE_MARKER not in pickled and POLICY_MARKER in pickled:
        raise LwbcError(f"--init-from {source}: not a teacher training state (a policy checkpoint); give a run "
                        "folder or its checkpoints/train_*.pt written by `lwbc train teacher`")
    return source


def _pickle_bytes(path: Path) -> bytes | None:
    """The pickle of a torch zip archive (``*/data.pkl``), or None when the file is not one."""
    try:
        with zipfile.ZipFile(path) as archive:
            names = [n for n in archive.namelist() if n.endswith("/data.pkl") or n == "data.pkl"]
            return archive.read(names[0]) if names else None
    except (OSError, zipfile.BadZipFile, ValueError):
        return None
