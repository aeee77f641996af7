"""A text's embedding does not depend on the texts encoded with it (bit-identical resume)."""

from __future__ import annotations

import numpy as np
import pytest

from lwbc.text import make_text_encoder


@pytest.mark.parametrize("name", ["hashing", "minilm"])
def test_embedding_is_the_same_alone_and_in_a_batch(name) -> None:
    """Bitwise equal: 'walk forward' alone, and beside a long text that makes a batch pad."""
    try:
        alone = make_text_encoder(name, cache_size=0) if name != "hashing" else make_text_encoder(name)
    except Exception as error:  # the MiniLM weights package is a dependency; say why if it is absent
        pytest.skip(f"{name} encoder unavailable: {error}")
    batched = make_text_encoder(name)
    a = alone.encode(["walk forward"])[0]
    long_text = "a person " + "walks slowly and carefully around the room " * 8
    b = batched.encode([long_text, "walk forward", "x"])[1]
    assert np.array_equal(a, b)
