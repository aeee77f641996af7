"""Output-path safety shared by every command that writes: nothing a user already has is lost.

Before any work starts, a command checks each output path with :func:`check_output_file` or
:func:`check_output_dir`:

- an output that *is* one of the command's inputs (same file, however it is spelt) is refused;
- an existing file is only replaced when it is of the kind being written, judged by its suffix
  *and* its first bytes (a ``.png`` that is a PNG, an ``.mcap`` that is an MCAP file, ...);
- a folder where a file is wanted (or a file where a folder is wanted), a parent that is a file,
  and a parent that cannot be created or written are each one clear error;
- files are written through :func:`atomic_output`: a temporary file beside the target that
  replaces it only when complete and is removed when writing fails.
"""

from __future__ import annotations

import os
import secrets
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path

from lwbc.errors import LwbcError

MAGIC: dict[str, tuple[bytes, ...]] = {
    ".png": (b"\x89PNG\r\n\x1a\n",),
    ".mcap": (b"\x89MCAP",),
    ".npz": (b"PK\x03\x04", b"PK\x05\x06"),
    ".pt": (b"PK\x03\x04",),
    ".zip": (b"PK\x03\x04",),
}
"""First bytes of the kinds lwbc writes (suffixes without a fixed signature are judged by suffix)."""


def _same_file(a: Path, b: Path) -> bool:
    try:
        return a.resolve() == b.resolve() or (a.exists() and b.exists() and os.path.samefile(a, b))
    except OSError:
        return False


def _looks_like(path: Path, suffix: str) -> bool:
    signatures = MAGIC.get(suffix)
    if signatures is None:
        return True
    try:
        with path.open("rb") as handle:
            head = handle.read(16)
    except OSError:
        return False
    return len(head) == 0 or any(head.startswith(s) for s in signatures)


def _check_parent(path: Path, what: str, named: Path | None = None) -> None:
    """``path`` can be created: its nearest existing ancestor is a writable folder (``named``: the
    path messages show, when it is not ``path`` itself)."""
    for parent in [path.parent, *path.parent.parents]:
        if parent.exists():
            if not parent.is_dir():
                raise LwbcError(f"{what} {named or path}: cannot write there, {parent} is a file, not a folder")
            if not os.access(parent, os.W_OK | os.X_OK):
                raise LwbcError(f"{what} {named or path}: cannot write in {parent} (permission denied)")
            return


def check_output_file(path: str | os.PathLike[str], what: str, suffixes: tuple[str, ...],
                      inputs: Iterable[str | os.PathLike[str] | None] = ()) -> Path:
    """Validate a file output before any work; returns it as a Path (see the module docstring).

    ``what`` names the option in messages (e.g. ``--out``); ``suffixes`` are the accepted
    endings (lower case, with the dot); ``inputs`` are the files the command reads.
    """
    out = Path(path)
    suffix = out.suffix.lower()
    for source in inputs:
        if source is not None and str(source) != "-" and _same_file(out, Path(source)):
            raise LwbcError(f"{what} {out} is one of this command's inputs; choose another output path")
    if out.is_dir():
        raise LwbcError(f"{what} {out} is a folder; give a file path ending in {' or '.join(suffixes)}")
    if suffixes and suffix not in suffixes:
        raise LwbcError(f"{what} {out}: expected a file ending in {' or '.join(suffixes)}")
    if out.exists() and not _looks_like(out, suffix):
        raise LwbcError(f"{what} {out} exists and is not a {suffix} file written by lwbc; refusing to replace it")
    _check_parent(out, what)
    return out


def check_output_dir(path: str | os.PathLike[str], what: str,
                     inputs: Iterable[str | os.PathLike[str] | None] = ()) -> Path:
    """Validate a folder output (created later by the command): not a file, not an input, writable."""
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise LwbcError(f"{what} {out} is a file; give a folder")
    for source in inputs:
        if source is not None and str(source) != "-" and _same_file(out, Path(source)):
            raise LwbcError(f"{what} {out} is one of this command's inputs; choose another folder")
    _check_parent(out / "x", what, named=out)  # the folder itself must be creatable, or exist and be writable
    return out


@contextmanager
def atomic_output(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it replaces ``path``, on failure it is removed."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    # not tempfile.mkstemp: its files are private (0600) and os.replace would keep that mode;
    # os.open with 0o666 gives the permissions a plain open() would (the umask applies)
    tmp = target.parent / f".{target.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp"
    os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
    try:
        yield tmp
        os.replace(tmp, target)
    finally:
        if tmp.exists():
            tmp.unlink()
