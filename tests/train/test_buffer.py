"""The DAgger experience buffer: FIFO order, capacity, sampling, memory bound, exact resume."""

from __future__ import annotations

import numpy as np
import pytest

from lwbc.errors import LwbcError
from lwbc.train.buffer import ExperienceBuffer, FieldSpec


def _buffer(capacity: int = 5) -> ExperienceBuffer:
    return ExperienceBuffer(capacity, {"x": FieldSpec((2,)), "i": FieldSpec((), "int32")})


def _rows(start: int, k: int) -> dict[str, np.ndarray]:
    i = np.arange(start, start + k)
    return {"x": np.stack([i, -i], axis=1).astype(np.float32), "i": i.astype(np.int32)}


def test_fifo_overwrites_the_oldest_rows_once_full() -> None:
    """After more rows than capacity only the newest remain, in insertion order."""
    buf = _buffer(5)
    buf.add(**_rows(0, 3))
    buf.add(**_rows(3, 4))
    assert len(buf) == 5 and buf.total_added == 7
    assert buf.oldest_first()["i"].tolist() == [2, 3, 4, 5, 6]
    assert np.array_equal(buf.oldest_first()["x"][:, 1], -buf.oldest_first()["i"])


def test_a_batch_larger_than_the_capacity_keeps_its_newest_rows() -> None:
    """One oversized add behaves like many small ones: the newest rows survive."""
    buf = _buffer(4)
    buf.add(**_rows(0, 10))
    assert buf.oldest_first()["i"].tolist() == [6, 7, 8, 9]


def test_sampling_draws_only_held_rows_and_is_seeded() -> None:
    """A partly filled buffer never returns its unused (zero) rows; a seed fixes the draw."""
    buf = _buffer(100)
    buf.add(**_rows(1, 10))
    a = buf.sample(500, np.random.default_rng(3))
    b = buf.sample(500, np.random.default_rng(3))
    assert a["x"].shape == (500, 2) and a["i"].dtype == np.int32
    assert set(a["i"].tolist()) <= set(range(1, 11)) and np.array_equal(a["i"], b["i"])


def test_an_epoch_visits_every_held_row_exactly_once() -> None:
    """One epoch is a permutation of the contents split into batches."""
    buf = _buffer(50)
    buf.add(**_rows(0, 23))
    batches = list(buf.epoch(10, np.random.default_rng(0)))
    assert [len(b["i"]) for b in batches] == [10, 10, 3]
    assert sorted(np.concatenate([b["i"] for b in batches]).tolist()) == list(range(23))


def test_the_memory_bound_is_enforced_up_front() -> None:
    """A buffer that would exceed its byte limit is refused with the sizes, before allocating."""
    with pytest.raises(LwbcError, match="exceeds the .* MiB limit; lower the capacity to at most 131072"):
        ExperienceBuffer(10**9, {"x": FieldSpec((2,))}, max_bytes=2**20)


def test_wrong_fields_or_shapes_are_rejected() -> None:
    """Adding a batch with a missing field or a mis-shaped row names the problem."""
    buf = _buffer()
    with pytest.raises(LwbcError, match="expected \\['i', 'x'\\]"):
        buf.add(x=np.zeros((2, 2), np.float32))
    with pytest.raises(LwbcError, match="field 'x' rows have shape \\(3,\\)"):
        buf.add(x=np.zeros((2, 3), np.float32), i=np.zeros(2, np.int32))


def test_state_round_trip_continues_exactly() -> None:
    """A restored buffer shuffles and overwrites exactly like the original (exact resume)."""
    a = _buffer(6)
    a.add(**_rows(0, 9))
    b = _buffer(6)
    b.load_state_dict(a.state_dict())
    a.add(**_rows(100, 2))
    b.add(**_rows(100, 2))
    ea = [x["i"].tolist() for x in a.epoch(4, np.random.default_rng(1))]
    eb = [x["i"].tolist() for x in b.epoch(4, np.random.default_rng(1))]
    assert ea == eb and a.oldest_first()["i"].tolist() == [5, 6, 7, 8, 100, 101]
