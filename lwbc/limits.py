"""Limits on every count and duration a user can set, checked before any work starts.

Each limit is far above what the shipped suites and plans use and far below what would exhaust
this kind of machine (a 1e9-second suite episode or plan line asks for terabytes of recorded
trajectory; 1e8 seeds never finish). Exceeding one is one :class:`~lwbc.errors.LwbcError` line
naming the setting, its value and the limit.
"""

from __future__ import annotations

import math

from lwbc.errors import LwbcError

MAX_SEEDS = 1000
"""Seeds (randomisation draws) per suite section."""
MAX_EPISODES = 100_000
"""Episodes one suite plans (items x seeds)."""
MAX_WORLDS = 4096
"""Worlds simulated together."""
MAX_EPISODE_S = 600.0
"""Length of one evaluation episode or experiment rollout (10 minutes of simulated time)."""
MAX_PLAN_S = 3600.0
"""One plan line, and a whole ``lwbc run`` plan (an hour of simulated time)."""
MAX_TEXT_CHARS = 1000
"""One text command (the encoders truncate far earlier; longer is a mistake, not a command)."""
MAX_IMAGE_PIXELS = 3840 * 2160
"""Rendered frame size (width x height), 4K."""
MAX_FPS = 1000.0
"""Frame rates (motion sources, renders)."""

LIMITS: dict[str, float] = {"seeds": MAX_SEEDS, "episodes": MAX_EPISODES, "worlds": MAX_WORLDS,
                            "episode_s": MAX_EPISODE_S, "plan_s": MAX_PLAN_S, "text_chars": MAX_TEXT_CHARS,
                            "image_pixels": MAX_IMAGE_PIXELS, "fps": MAX_FPS}
"""Every limit by name (the README's table)."""


def check_limit(what: str, value: float, limit: float, minimum: float | None = None) -> float:
    """Return ``value`` if it is finite and within [minimum, limit], else raise naming ``what``."""
    if not isinstance(value, (int, float)) or not math.isfinite(value):
        raise LwbcError(f"{what} must be a finite number, got {value!r}")
    if value > limit:
        raise LwbcError(f"{what} = {value:g} is above lwbc's limit of {limit:g}")
    if minimum is not None and value < minimum:
        raise LwbcError(f"{what} = {value:g} is below the minimum of {minimum:g}")
    return value
