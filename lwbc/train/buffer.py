"""A fixed-capacity FIFO experience buffer of named numpy fields, for DAgger distillation.

Every field is a preallocated array ``(capacity, *shape)``; ``add`` writes a batch of rows at
the write head and wraps around, overwriting the oldest rows once the buffer is full. Memory is
allocated once, up front, and bounded by ``max_bytes`` (the constructor refuses a buffer that
would exceed it, naming the sizes), so a run cannot grow out of memory halfway through.

``sample`` draws rows uniformly with replacement; ``epoch`` yields one pass over the current
contents in a random order (the paper's "one epoch per iteration"). The state (arrays, head,
fill) round-trips through ``state_dict`` / ``load_state_dict`` for exact resume.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass

import numpy as np

from lwbc.errors import LwbcError

DEFAULT_MAX_BYTES = 2 * 1024**3
"""Refuse buffers larger than 2 GiB unless asked for explicitly."""


@dataclass(frozen=True)
class FieldSpec:
    """One stored quantity: per-row shape and numpy dtype name."""

    shape: tuple[int, ...]
    dtype: str = "float32"

    def __post_init__(self) -> None:
        if any(int(s) < 1 for s in self.shape):
            raise LwbcError(f"buffer field shape must have positive sizes, got {self.shape}")
        np.dtype(self.dtype)  # raises TypeError on nonsense: a programming error, not user input

    @property
    def row_bytes(self) -> int:
        """Bytes one row of this field takes."""
        return int(np.prod(self.shape, dtype=np.int64)) * np.dtype(self.dtype).itemsize


class ExperienceBuffer:
    """FIFO ring buffer over named fields (see the module docstring)."""

    def __init__(self, capacity: int, fields: Mapping[str, FieldSpec], max_bytes: int = DEFAULT_MAX_BYTES) -> None:
        if capacity < 1:
            raise LwbcError(f"buffer capacity must be at least 1 row, got {capacity}")
        if not fields:
            raise LwbcError("an experience buffer needs at least one field")
        self.capacity = int(capacity)
        self.fields = dict(fields)
        row = sum(spec.row_bytes for spec in self.fields.values())
        need = row * self.capacity
        if need > max_bytes:
            raise LwbcError(f"experience buffer of {self.capacity} rows x {row} bytes = {need / 2**20:.0f} MiB "
                            f"exceeds the {max_bytes / 2**20:.0f} MiB limit; lower the capacity to at most "
                            f"{max_bytes // row} rows or raise the limit")
        self.data = {name: np.zeros((self.capacity, *spec.shape), dtype=spec.dtype)
                     for name, spec in self.fields.items()}
        self.head = 0
        """Row the next ``add`` writes first."""
        self.size = 0
        """Rows currently held (at most ``capacity``)."""
        self.total_added = 0
        """Rows ever added (the oldest ``total_added - size`` were overwritten)."""

    def __len__(self) -> int:
        return self.size

    @property
    def nbytes(self) -> int:
        """Bytes allocated for all fields."""
        return sum(a.nbytes for a in self.data.values())

    def add(self, **batch: np.ndarray) -> None:
        """Append one row per leading index of every field (all fields, same row count)."""
        if set(batch) != set(self.fields):
            raise LwbcError(f"buffer add: got fields {sorted(batch)}, expected {sorted(self.fields)}")
        rows = {len(np.asarray(v)) for v in batch.values()}
        if len(rows) != 1:
            raise LwbcError(f"buffer add: fields have different row counts {sorted(rows)}")
        k = rows.pop()
        for name, value in batch.items():
            arr = np.asarray(value)
            if arr.shape[1:] != self.fields[name].shape:
                raise LwbcError(f"buffer add: field {name!r} rows have shape {arr.shape[1:]}, "
                                f"expected {self.fields[name].shape}")
        if k == 0:
            return
        # a batch larger than the buffer keeps only its newest rows, as sequential adds would
        skip = max(k - self.capacity, 0)
        idx = (self.head + np.arange(skip, k)) % self.capacity
        for name, value in batch.items():
            self.data[name][idx] = np.asarray(value)[skip:]
        self.head = int((self.head + k) % self.capacity)
        self.size = min(self.size + k, self.capacity)
        self.total_added += k

    def _rows(self, idx: np.ndarray) -> dict[str, np.ndarray]:
        return {name: arr[idx] for name, arr in self.data.items()}

    def sample(self, batch_size: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
        """``batch_size`` rows drawn uniformly (with replacement) from the current contents."""
        if self.size == 0:
            raise LwbcError("cannot sample from an empty experience buffer")
        if batch_size < 1:
            raise LwbcError(f"batch size must be at least 1, got {batch_size}")
        return self._rows(rng.integers(self.size, size=batch_size))

    def epoch(self, batch_size: int, rng: np.random.Generator) -> Iterator[dict[str, np.ndarray]]:
        """One pass over the current contents in a random order, ``batch_size`` rows at a time
        (the last batch may be smaller)."""
        if batch_size < 1:
            raise LwbcError(f"batch size must be at least 1, got {batch_size}")
        order = rng.permutation(self.size)
        for start in range(0, self.size, batch_size):
            yield self._rows(order[start:start + batch_size])

    def oldest_first(self) -> dict[str, np.ndarray]:
        """The current contents in insertion order (oldest row first)."""
        start = self.head if self.size == self.capacity else 0
        return self._rows((start + np.arange(self.size)) % self.capacity)

    # -- exact resume ------------------------------------------------------------------------
    def state_dict(self) -> dict[str, np.ndarray]:
        """The filled rows of every field, in storage order, plus counters, as numpy arrays.

        Storage order (not insertion order) is kept so that a restored buffer shuffles and
        samples exactly as the original would have.
        """
        # rows are filled from 0 upwards before wrapping, so the first ``size`` rows are the held ones
        out = {f"field_{k}": v[:self.size].copy() for k, v in self.data.items()}
        out["counters"] = np.array([self.size, self.head, self.total_added], dtype=np.int64)
        return out

    def load_state_dict(self, state: Mapping[str, np.ndarray]) -> None:
        """Restore what :meth:`state_dict` returned, into a buffer of the same fields."""
        missing = [k for k in self.fields if f"field_{k}" not in state] + ([] if "counters" in state else ["counters"])
        if missing:
            raise LwbcError(f"saved experience buffer lacks {', '.join(missing)}")
        size, head, total = (int(x) for x in np.asarray(state["counters"]))
        if size > self.capacity:
            raise LwbcError(f"saved experience buffer holds {size} rows, more than this buffer's capacity "
                            f"{self.capacity}; resume with the same buffer capacity")
        for name in self.fields:
            rows = np.asarray(state[f"field_{name}"])
            if rows.shape != (size, *self.fields[name].shape):
                raise LwbcError(f"saved experience buffer field {name!r} has shape {rows.shape}, expected "
                                f"{(size, *self.fields[name].shape)}")
            self.data[name][:size] = rows
        self.size, self.head, self.total_added = size, head % self.capacity, total
