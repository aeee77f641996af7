"""Adaptive reference-state initialisation: start episodes where the policy fails.

Uniform start phases spend most samples on what the policy already does (standing, the easy
middle of a walk) and few on the second it keeps falling in. Each clip is cut into bins of
``bin_s`` seconds; a failure at time t adds 1 to t's bin and half to the bin before (the fall
is usually caused a moment before it is detected); all counts decay by ``decay`` per finished
episode, so the distribution follows the policy as it improves. A start is drawn in two levels:
the clip (``clip_uniform_share`` uniform, the rest by the clip's failure mass) and then the bin
within it (``bin_uniform_share`` uniform, the rest by failures), then a uniform time in the bin.
"""

from __future__ import annotations

import numpy as np

from lwbc.errors import LwbcError


class PhaseSampler:
    """Failure-weighted start phases over the bins of every clip."""

    def __init__(self, duration_s: np.ndarray, bin_s: float = 1.0, clip_uniform_share: float = 0.5,
                 bin_uniform_share: float = 0.2, decay: float = 0.999) -> None:
        if bin_s <= 0 or not 0 <= clip_uniform_share <= 1 or not 0 <= bin_uniform_share <= 1 or not 0 < decay <= 1:
            raise LwbcError("phase sampler: bin_s > 0, shares in [0, 1] and decay in (0, 1] are required")
        self.duration_s = np.asarray(duration_s, np.float64)
        self.bin_s = float(bin_s)
        self.clip_uniform_share, self.bin_uniform_share, self.decay = clip_uniform_share, bin_uniform_share, decay
        self.num_bins = np.maximum(1, np.ceil(self.duration_s / self.bin_s - 1e-9)).astype(np.int64)
        self.first_bin = np.concatenate([[0], np.cumsum(self.num_bins)[:-1]]).astype(np.int64)
        self.clip_of_bin = np.repeat(np.arange(len(self.num_bins)), self.num_bins)
        self.failures = np.zeros(int(self.num_bins.sum()))
        """Decayed failure counts per bin (all clips, concatenated)."""

    def bin_index(self, clip: np.ndarray, time_s: np.ndarray) -> np.ndarray:
        """Global bin of each (clip, time)."""
        clip = np.asarray(clip, np.int64)
        local = np.clip((np.asarray(time_s) / self.bin_s).astype(np.int64), 0, self.num_bins[clip] - 1)
        return self.first_bin[clip] + local

    def record(self, clip: np.ndarray, time_s: np.ndarray, failed: np.ndarray) -> None:
        """Finished episodes: decay every count once per episode, then add the failures."""
        clip, failed = np.asarray(clip, np.int64), np.asarray(failed, bool)
        if len(clip) == 0:
            return
        self.failures *= self.decay ** len(clip)
        bins = self.bin_index(clip[failed], np.asarray(time_s)[failed])
        np.add.at(self.failures, bins, 1.0)
        earlier = bins - 1
        same_clip = (earlier >= 0) & (self.clip_of_bin[np.maximum(earlier, 0)] == clip[failed])
        np.add.at(self.failures, earlier[same_clip], 0.5)

    def clip_probabilities(self, allowed: np.ndarray | None = None) -> np.ndarray:
        """(C,) probability of starting in each clip (``allowed``: a mask, e.g. the curriculum's)."""
        c = len(self.num_bins)
        mask = np.ones(c, bool) if allowed is None else np.asarray(allowed, bool)
        mass = np.bincount(self.clip_of_bin, weights=self.failures, minlength=c) * mask
        uniform = mask / max(mask.sum(), 1)
        if mass.sum() <= 0:
            return uniform
        return self.clip_uniform_share * uniform + (1.0 - self.clip_uniform_share) * mass / mass.sum()

    def bin_probabilities(self, clip: int) -> np.ndarray:
        """Probability of each bin of one clip."""
        lo, n = self.first_bin[clip], self.num_bins[clip]
        fail = self.failures[lo:lo + n]
        uniform = np.full(n, 1.0 / n)
        if fail.sum() <= 0:
            return uniform
        return self.bin_uniform_share * uniform + (1.0 - self.bin_uniform_share) * fail / fail.sum()

    def sample(self, k: int, rng: np.random.Generator, latest_start_s: np.ndarray,
               allowed: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """k start (clip, time) pairs; times are clipped to each clip's ``latest_start_s``."""
        clips = rng.choice(len(self.num_bins), size=k, p=self.clip_probabilities(allowed))
        times = np.empty(k)
        for i, c in enumerate(clips):
            b = rng.choice(int(self.num_bins[c]), p=self.bin_probabilities(int(c)))
            times[i] = (b + rng.random()) * self.bin_s
        return clips, np.minimum(times, np.asarray(latest_start_s)[clips])

    def get_state(self) -> np.ndarray:
        """The evolving counts (for exact resume)."""
        return self.failures.copy()

    def set_state(self, failures: np.ndarray) -> None:
        """Restore :meth:`get_state`'s counts (same clips and bin size)."""
        if failures.shape != self.failures.shape:
            raise LwbcError(f"phase sampler state has {failures.shape[0]} bins, this library {self.failures.shape[0]}")
        self.failures[...] = failures
