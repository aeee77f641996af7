"""Text encoders: interface, cache, MiniLM behaviour, factory and checkpoint-match errors."""

from __future__ import annotations

import numpy as np
import pytest

from lwbc.errors import LwbcError
from lwbc.text import HashingEncoder, check_encoder_matches, make_text_encoder

CLOSE_A = "a person waves with the right hand"
CLOSE_B = "someone is waving their right arm"
FAR = "a person jumps forward"


@pytest.fixture(scope="module")
def minilm():
    """The real MiniLM, loaded once for the module (loading is the slow part)."""
    return make_text_encoder("minilm")


def test_hashing_shape_dtype_and_unit_rows() -> None:
    """Every encoder returns float32 (N, dim) so the students can consume it unchanged."""
    enc = HashingEncoder(dim=32)
    out = enc.encode(["walk forward", "wave", "turn left slowly"])
    assert out.shape == (3, 32) and out.dtype == np.float32
    np.testing.assert_allclose(np.linalg.norm(out, axis=1), 1.0, rtol=1e-6)


def test_cache_encodes_identical_strings_once() -> None:
    """Repeated commands in the 50 Hz loop must be served from the cache, not re-encoded."""
    enc = HashingEncoder(dim=16)
    calls: list[list[str]] = []
    inner = enc._encode_batch
    enc._encode_batch = lambda texts: calls.append(list(texts)) or inner(texts)  # type: ignore[method-assign]
    first = enc.encode(["wave", "wave", "walk"])
    second = enc.encode(["walk", "wave"])
    assert calls == [["wave"], ["walk"]]  # each distinct text once, one text per forward pass
    np.testing.assert_array_equal(second, first[[2, 0]])
    info = enc.cache_info()
    assert (info.misses, info.hits, info.currsize) == (2, 3, 2)


def test_cache_returns_copies() -> None:
    """Editing a returned array in place must not corrupt later lookups."""
    enc = HashingEncoder(dim=16)
    enc.encode(["wave"])[0] += 5.0
    np.testing.assert_allclose(np.linalg.norm(enc.encode(["wave"])), 1.0, rtol=1e-6)


def test_cache_evicts_least_recently_used() -> None:
    """A bounded cache keeps memory flat over long evaluations with many captions."""
    enc = HashingEncoder(dim=16, cache_size=2)
    enc.encode(["a", "b"])
    enc.encode(["a"])
    enc.encode(["c"])
    assert enc.cache_info().currsize == 2 and "b" not in enc._cache and "a" in enc._cache


def test_encode_rejects_a_bare_string() -> None:
    """A single str would otherwise be iterated character by character."""
    with pytest.raises(LwbcError, match="list of strings"):
        HashingEncoder().encode("wave")  # type: ignore[arg-type]


def test_unknown_encoder_lists_valid_names() -> None:
    """A typo in --text-encoder must say which names exist."""
    with pytest.raises(LwbcError, match="unknown text encoder 'bert'; valid: minilm, clip, hashing"):
        make_text_encoder("bert")


def test_unknown_option_lists_valid_options() -> None:
    """Misspelt encoder options fail with the accepted keyword names."""
    with pytest.raises(LwbcError, match="unknown option.*dims.*valid: dim, cache_size"):
        make_text_encoder("hashing", dims=8)


def test_encoder_mismatch_message_names_both() -> None:
    """Evaluating a student with another encoder must fail before producing nonsense actions."""
    meta = {"kind": "cvae", "source": "runs/cvae.pt", "text_encoder": {"id": "minilm:all-MiniLM-L6-v2", "dim": 384}}
    with pytest.raises(LwbcError, match=r"runs/cvae.pt was trained with text encoder 'minilm:all-MiniLM-L6-v2' "
                                        r"\(384-d\) but the evaluation uses 'hashing:64' \(64-d\); it needs the "
                                        r"minilm encoder"):
        check_encoder_matches(meta, HashingEncoder(64))
    check_encoder_matches({"text_encoder": {"id": "hashing:64", "dim": 64}}, HashingEncoder(64))


def test_minilm_shape_and_unit_norm(minilm) -> None:
    """MiniLM gives 384-d unit vectors (sentence-transformers' Normalize module)."""
    out = minilm.encode([CLOSE_A, FAR])
    assert minilm.dim == 384 and out.shape == (2, 384) and out.dtype == np.float32
    np.testing.assert_allclose(np.linalg.norm(out, axis=1), 1.0, atol=1e-5)


def test_minilm_semantic_sanity(minilm) -> None:
    """Paraphrases of one command must be closer than different commands, or text conditioning is useless."""
    a, b, far = minilm.encode([CLOSE_A, CLOSE_B, FAR])
    assert a @ b > a @ far + 0.2 and a @ b > b @ far + 0.2


def test_minilm_matches_sentence_transformers(minilm) -> None:
    """Our mean pooling + normalisation reproduces the reference library's embeddings."""
    from sentence_transformers import SentenceTransformer

    from lwbc.text.encoders import minilm_model_dir

    reference = SentenceTransformer(str(minilm_model_dir()), device="cpu")
    texts = [CLOSE_A, "", "turn around " * 200]
    np.testing.assert_allclose(minilm.encode(texts), reference.encode(texts), atol=1e-5)


def test_minilm_empty_string_is_finite(minilm) -> None:
    """An empty command (no caption) must still give a usable, finite embedding."""
    out = minilm.encode([""])
    assert np.all(np.isfinite(out)) and abs(float(np.linalg.norm(out)) - 1.0) < 1e-5


def test_minilm_truncates_long_texts_at_256_word_pieces(minilm) -> None:
    """Over-long captions are cut like the tokenizer does: only the first 256 word pieces count."""
    long_a, long_b = minilm.encode(["walk " * 400, "walk " * 300])
    np.testing.assert_array_equal(long_a, long_b)
    assert minilm.max_tokens == 256
