"""The one exception type every lwbc failure a user can cause derives from."""

from __future__ import annotations


class LwbcError(Exception):
    """A user-facing error: the message alone says what went wrong and what is valid.

    The CLI prints ``str(error)`` on stderr and exits non-zero, without a traceback.
    """


def choices_message(what: str, value: object, valid: list[str] | tuple[str, ...]) -> str:
    """Format "unknown <what> 'value'; valid: a, b, c" for error messages."""
    return f"unknown {what} {value!r}; valid: {', '.join(map(str, valid))}"


def short_reason(error: BaseException, limit: int = 200) -> str:
    """What a library exception says, in at most ``limit`` characters of one plain line.

    Colour codes are removed; for torch's weights-only unpickling failures (a paragraph of advice
    with the reason at the end) the first sentence of the ``WeightsUnpickler error`` line is the
    reason; a long text is cut after its last whole sentence or word that fits (a cut word is
    marked with "...").
    """
    import re

    text = re.sub(r"\x1b\[[0-9;]*[A-Za-z]", "", str(error))
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    marked = [line.split(":", 1)[1].strip() for line in lines if line.startswith("WeightsUnpickler error:")]
    # its first sentence is the reason; the rest is advice to allow-list classes, not for lwbc files
    reason = marked[0].split(". ")[0] if marked else (lines[0] if lines else type(error).__name__)
    if len(reason) <= limit:
        return reason
    head = reason[:limit]
    end = head.rfind(". ")
    return head[:end + 1] if end > limit // 2 else head[:head.rfind(" ")].rstrip(",;:") + " ..."
