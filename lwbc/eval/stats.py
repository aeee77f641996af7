"""Aggregates with bootstrap confidence intervals, and paired differences between two policies.

The resampling unit is the episode: every (clip or command, seed) pair is one episode, so a
resample draws episodes with replacement across clips and seeds alike. Intervals are percentile
bootstrap intervals from :data:`NUM_RESAMPLES` resamples of a generator with a fixed seed, so the
same values always give the same interval. NaN values (a metric undefined for an episode) are
dropped before resampling and counted out of ``n``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from lwbc.errors import LwbcError

NUM_RESAMPLES = 2000
CONFIDENCE = 0.95
BOOTSTRAP_SEED = 0


@dataclass(frozen=True)
class Aggregate:
    """Mean of a metric over episodes with its bootstrap confidence interval."""

    mean: float
    ci_low: float
    ci_high: float
    n: int
    """Episodes that had a value."""

    def to_dict(self) -> dict[str, float | int]:
        """JSON-ready form (NaN becomes None)."""
        return {k: (None if isinstance(v, float) and not np.isfinite(v) else v) for k, v in asdict(self).items()}


def bootstrap_mean_ci(values: np.ndarray | list[float], num_resamples: int = NUM_RESAMPLES,
                      confidence: float = CONFIDENCE, seed: int = BOOTSTRAP_SEED) -> Aggregate:
    """Mean and percentile-bootstrap interval of ``values`` (NaNs dropped); NaN fields when empty."""
    if not 0.0 < confidence < 1.0:
        raise LwbcError(f"confidence must lie in (0, 1), got {confidence}")
    if num_resamples < 1:
        raise LwbcError(f"num_resamples must be >= 1, got {num_resamples}")
    x = np.asarray(values, np.float64).ravel()
    x = x[np.isfinite(x)]
    if len(x) == 0:
        return Aggregate(float("nan"), float("nan"), float("nan"), 0)
    rng = np.random.default_rng(seed)
    means = x[rng.integers(len(x), size=(num_resamples, len(x)))].mean(axis=1)
    tail = 100.0 * (1.0 - confidence) / 2.0
    low, high = np.percentile(means, [tail, 100.0 - tail])
    return Aggregate(float(x.mean()), float(low), float(high), len(x))


def paired_difference(values_a: np.ndarray | list[float], values_b: np.ndarray | list[float],
                      num_resamples: int = NUM_RESAMPLES, confidence: float = CONFIDENCE,
                      seed: int = BOOTSTRAP_SEED) -> Aggregate:
    """Mean of ``a - b`` over matched episodes (same index = same episode) with its bootstrap CI.

    Pairing removes the spread the two policies share (clip difficulty, randomisation draw), so
    the interval is that of the difference itself; an episode missing on either side is dropped.
    """
    a, b = np.asarray(values_a, np.float64).ravel(), np.asarray(values_b, np.float64).ravel()
    if a.shape != b.shape:
        raise LwbcError(f"paired difference needs one value per episode on both sides, got {len(a)} and {len(b)}")
    return bootstrap_mean_ci(a - b, num_resamples, confidence, seed)


__all__ = ["NUM_RESAMPLES", "CONFIDENCE", "BOOTSTRAP_SEED", "Aggregate", "bootstrap_mean_ci", "paired_difference"]
