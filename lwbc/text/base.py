"""The text-encoder interface and its embedding cache (every encoder of :mod:`lwbc.text` derives from it).

``encode(list[str]) -> float32 (N, dim)``, identified by ``id`` and ``dim``; identical strings are
encoded once and then served from an LRU cache (``cache_info()``).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections import OrderedDict
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from lwbc.errors import LwbcError

DEFAULT_CACHE_SIZE = 4096


class CacheInfo(NamedTuple):
    """Embedding-cache statistics (the same fields as ``functools.lru_cache``)."""

    hits: int
    misses: int
    maxsize: int
    currsize: int


class TextEncoder(ABC):
    """A text encoder: ``encode(list[str]) -> float32 (N, dim)`` with an LRU embedding cache."""

    id: str
    """Identifies the model and its weights; stored in checkpoints."""
    dim: int
    """Embedding size D."""

    def __init__(self, cache_size: int = DEFAULT_CACHE_SIZE) -> None:
        if cache_size < 0:
            raise LwbcError(f"cache_size must be >= 0, got {cache_size}")
        self._cache: OrderedDict[str, np.ndarray] = OrderedDict()
        self._cache_size = cache_size
        self._hits = 0
        self._misses = 0

    @abstractmethod
    def _encode_batch(self, texts: list[str]) -> np.ndarray:
        """Encode distinct strings without the cache; returns float32 ``(len(texts), dim)``."""

    def encode(self, texts: Sequence[str]) -> np.ndarray:
        """Embed each text; identical strings (within and across calls) are encoded once."""
        if isinstance(texts, str) or not all(isinstance(t, str) for t in texts):
            raise LwbcError(f"{self.id}: encode takes a list of strings, got {type(texts).__name__}"
                            f" {str(texts)[:60]!r}")
        out = np.empty((len(texts), self.dim), dtype=np.float32)
        todo: dict[str, list[int]] = {}
        for i, text in enumerate(texts):
            cached = self._cache.get(text)
            if cached is not None:
                self._cache.move_to_end(text)
                self._hits += 1
                out[i] = cached
            else:
                # A string repeated inside one call counts as one miss: it is encoded once.
                if text in todo:
                    self._hits += 1
                else:
                    self._misses += 1
                todo.setdefault(text, []).append(i)
        if todo:
            unique = list(todo)
            # one text per forward pass: a batched transformer pads to the longest text, which moves
            # embeddings by ~1e-7 with the batch's other texts, and rollouts amplify that; this way
            # a text's embedding is the same whatever it is encoded with (interrupted-and-resumed
            # evaluations are byte-identical to uninterrupted ones)
            emb = np.concatenate([np.asarray(self._encode_batch([text]), dtype=np.float32) for text in unique])
            if emb.shape != (len(unique), self.dim):
                raise LwbcError(f"{self.id}: encoder returned shape {emb.shape}, expected {(len(unique), self.dim)}")
            for text, row in zip(unique, emb):
                out[todo[text]] = row
                self._remember(text, row)
        return out

    def _remember(self, text: str, row: np.ndarray) -> None:
        if self._cache_size == 0:
            return
        self._cache[text] = row.copy()
        if len(self._cache) > self._cache_size:
            self._cache.popitem(last=False)

    def cache_info(self) -> CacheInfo:
        """Hits, misses, capacity and current size of the embedding cache."""
        return CacheInfo(self._hits, self._misses, self._cache_size, len(self._cache))

    def cache_clear(self) -> None:
        """Forget all cached embeddings and reset the statistics."""
        self._cache.clear()
        self._hits = self._misses = 0

    def describe(self) -> dict[str, Any]:
        """``{"id", "dim"}``: what a checkpoint records about its text encoder."""
        return {"id": self.id, "dim": int(self.dim)}


__all__ = ["DEFAULT_CACHE_SIZE", "CacheInfo", "TextEncoder"]
