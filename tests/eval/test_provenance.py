"""Provenance helpers shared by suites and rollouts: hashes, versions, a student's text encoder."""

import hashlib

import pytest

from lwbc.errors import LwbcError
from lwbc.eval.provenance import VERSIONED_PACKAGES, encoder_for, file_sha256, package_versions


def test_file_sha256_is_the_hash_of_the_bytes(tmp_path) -> None:
    """Result files name a checkpoint by this hash; it must be the plain SHA-256 of the file (over 1 MiB too)."""
    path = tmp_path / "blob.bin"
    data = bytes(range(256)) * 5000
    path.write_bytes(data)
    assert file_sha256(path) == hashlib.sha256(data).hexdigest()
    with pytest.raises(LwbcError, match="nope.pt: cannot read the file to hash it"):
        file_sha256(tmp_path / "nope.pt")


def test_package_versions_cover_the_listed_packages() -> None:
    """Every listed package is reported; installed ones with their version string."""
    versions = package_versions()
    assert tuple(versions) == VERSIONED_PACKAGES
    assert versions["numpy"] and versions["mujoco"] and versions["lwbc"]


def test_encoder_for_rebuilds_the_named_encoder() -> None:
    """A student runs with the encoder (family and size) its checkpoint names."""
    encoder = encoder_for({"kind": "cvae", "text_encoder": {"id": "hashing:64", "dim": 64}})
    assert encoder.id == "hashing:64" and encoder.dim == 64


def test_encoder_for_refuses_teachers_and_unknown_encoders() -> None:
    """A checkpoint without a text encoder, or with an unknown one, is one clear message naming the choices."""
    with pytest.raises(LwbcError, match=r"t.pt \(teacher\) takes no text command"):
        encoder_for({"kind": "teacher", "source": "t.pt"})
    with pytest.raises(LwbcError, match="s.pt: .*'bert'.*minilm"):
        encoder_for({"kind": "cvae", "source": "s.pt", "text_encoder": {"id": "bert", "dim": 8}})
