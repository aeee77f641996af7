"""What identifies an evaluation's inputs: file hashes, package versions, a student's text encoder.

Result folders (``summary.json``) and rollout recordings (the MCAP ``lwbc`` record) both store
these, so a number can be traced to the exact checkpoint bytes and the library versions that
produced it; a student is always evaluated with the text encoder its checkpoint names.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Mapping
from importlib import metadata
from typing import TYPE_CHECKING, Any

from lwbc.errors import LwbcError, choices_message

if TYPE_CHECKING:
    from lwbc.text.encoders import TextEncoder

VERSIONED_PACKAGES: tuple[str, ...] = ("lwbc", "numpy", "scipy", "mujoco", "torch", "pandas", "onnxruntime",
                                       "mcap")
"""Packages whose versions decide an evaluation's numbers or its files."""


def file_sha256(path: str | os.PathLike[str]) -> str:
    """Hex SHA-256 of a file's bytes (identifies the exact checkpoint a result came from)."""
    digest = hashlib.sha256()
    try:
        with open(path, "rb") as handle:
            for block in iter(lambda: handle.read(1 << 20), b""):
                digest.update(block)
    except OSError as err:
        raise LwbcError(f"{path}: cannot read the file to hash it ({err.strerror})") from err
    return digest.hexdigest()


def package_versions() -> dict[str, str | None]:
    """Installed versions of :data:`VERSIONED_PACKAGES` (None for a package that is not installed)."""
    out: dict[str, str | None] = {}
    for name in VERSIONED_PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def encoder_for(meta: Mapping[str, Any]) -> TextEncoder:
    """Build the text encoder a student checkpoint names (``minilm``, ``clip`` or ``hashing:<dim>``)."""
    from lwbc.text.encoders import TEXT_ENCODER_NAMES, check_encoder_matches, make_text_encoder

    source = meta.get("source", "the checkpoint")
    want = meta.get("text_encoder")
    if not want:
        raise LwbcError(f"{source} ({meta.get('kind', '?')}) takes no text command; only a student "
                        "checkpoint (cvae or mlp) names a text encoder")
    family = str(want.get("id", "")).partition(":")[0]
    if family not in TEXT_ENCODER_NAMES:
        raise LwbcError(f"{source}: " + choices_message("text encoder", want.get("id"), TEXT_ENCODER_NAMES))
    encoder = make_text_encoder(family, dim=int(want["dim"])) if family == "hashing" else make_text_encoder(family)
    check_encoder_matches(meta, encoder)
    return encoder


__all__ = ["VERSIONED_PACKAGES", "file_sha256", "package_versions", "encoder_for"]
