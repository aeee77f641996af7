"""Fixtures for the motion loader tests: the real CMU clips, when they are on disk."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[2]
CMU_ENV = "LWBC_CMU_DIR"


@pytest.fixture(scope="session")
def cmu_dir() -> Path:
    """The CMU clip folder (``../shared/data/cmu`` beside the repository, or $LWBC_CMU_DIR)."""
    folder = Path(os.environ.get(CMU_ENV) or REPO_ROOT.parent / "shared" / "data" / "cmu")
    if not (folder / "manifest.json").is_file():
        pytest.skip(f"CMU clips not found at {folder} (set {CMU_ENV} to the folder holding manifest.json)")
    return folder
