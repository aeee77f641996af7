"""Shared fixtures: small reference clips made from the G1's own kinematics."""

from __future__ import annotations

import pytest
from clipfactory import make_clip

from lwbc.motion.library import MotionClip


@pytest.fixture(scope="session")
def tiny_clips() -> list[MotionClip]:
    return [make_clip("stand_wave", "easy", 3.0, 0.5, 0.0), make_clip("sway", "hard", 3.0, 0.0, 0.02)]
