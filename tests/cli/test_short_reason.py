"""Library error texts in lwbc's messages: the reason, whole, on one plain line."""

from __future__ import annotations

from lwbc.errors import short_reason

TORCH_TEXT = ("Weights only load failed. This file can still be loaded, to do so you have two options, "
              "\x1b[1mdo those steps only if you trust the source of the checkpoint\x1b[0m. \n\t(1) In PyTorch 2.6 "
              "... arbitrary code execution.\n\tWeightsUnpickler error: Unsupported global: GLOBAL datetime.datetime "
              "was not an allowed global by default. Please use `torch.serialization.add_safe_globals([...])`.\n\n"
              "Check the documentation of torch.load to learn more.")


def test_torchs_weights_only_refusal_gives_its_reason_not_its_advice() -> None:
    assert short_reason(RuntimeError(TORCH_TEXT)) == (
        "Unsupported global: GLOBAL datetime.datetime was not an allowed global by default")


def test_long_texts_end_at_a_sentence_or_a_word() -> None:
    """Never mid-word: after the last whole sentence that fits, else the last whole word and '...'."""
    sentences = "The first sentence says enough to fill more than half of the limit. " * 3
    assert short_reason(ValueError(sentences), limit=100) == (
        "The first sentence says enough to fill more than half of the limit.")
    words = short_reason(ValueError("abcdefghi " * 30), limit=55)
    assert words == "abcdefghi abcdefghi abcdefghi abcdefghi abcdefghi ..."
    assert short_reason(ValueError("line one\nline two")) == "line one" and short_reason(KeyError()) == "KeyError"
