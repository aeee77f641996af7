"""The one exception type every lwbc failure a user can cause derives from."""

from __future__ import annotations


class LwbcError(Exception):
    """A user-facing error: the message alone says what went wrong and what is valid.

    The CLI prints ``str(error)`` on stderr and exits non-zero, without a traceback.
    """


def choices_message(what: str, value: object, valid: list[str] | tuple[str, ...]) -> str:
    """Format "unknown <what> 'value'; valid: a, b, c" for error messages."""
    return f"unknown {what} {value!r}; valid: {', '.join(map(str, valid))}"
