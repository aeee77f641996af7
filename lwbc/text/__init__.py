"""Text encoders (MiniLM, CLIP, hashing) behind one interface, with an embedding cache."""

from lwbc.text.encoders import (
    DEFAULT_TEXT_ENCODER,
    TEXT_ENCODER_NAMES,
    CacheInfo,
    HashingEncoder,
    MiniLmEncoder,
    TextEncoder,
    check_encoder_matches,
    make_text_encoder,
)

__all__ = [
    "DEFAULT_TEXT_ENCODER", "TEXT_ENCODER_NAMES", "CacheInfo", "HashingEncoder", "MiniLmEncoder",
    "TextEncoder", "check_encoder_matches", "make_text_encoder",
]
