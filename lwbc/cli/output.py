"""What the command line prints: one JSON object last on stdout, human text, and the progress
that the stages report.

Stages never print: they return results and report progress through :mod:`logging` (loggers
under ``lwbc``). :func:`show_progress` sends those records to stderr as bare lines, the way the
commands have always printed them.
"""

from __future__ import annotations

import json
import logging
import sys
from typing import Any


def print_json(obj: dict) -> None:
    """Print one JSON object on a single line of stdout (the last thing a ``--json`` command prints)."""
    sys.stdout.write(json.dumps(obj, sort_keys=False) + "\n")
    sys.stdout.flush()


def print_text(text: str, as_json: bool = False) -> None:
    """Human-readable text: stdout, or stderr when ``--json`` keeps stdout for the JSON line."""
    print(text, file=sys.stderr if as_json else sys.stdout)


def print_err(text: str) -> None:
    """One progress or warning line on stderr."""
    print(text, file=sys.stderr, flush=True)


def emit(result: dict[str, Any], as_json: bool) -> int:
    """A command's result dict: one JSON line with ``--json``, indented JSON otherwise; exit status 0."""
    if as_json:
        print_json(result)
    else:
        print(json.dumps(result, indent=2))
    return 0


class _StderrHandler(logging.Handler):
    """Writes each record's message to the *current* ``sys.stderr`` (tests swap it), flushed."""

    def emit(self, record: logging.LogRecord) -> None:
        """Write one record as one bare line."""
        try:
            sys.stderr.write(self.format(record) + "\n")
            sys.stderr.flush()
        except Exception:  # a closed stream must not turn progress into a crash
            self.handleError(record)


def show_progress() -> None:
    """Route the stages' progress (``lwbc.*`` loggers, INFO and up) to stderr, once per process."""
    root = logging.getLogger("lwbc")
    if not any(isinstance(h, _StderrHandler) for h in root.handlers):
        handler = _StderrHandler()
        handler.setFormatter(logging.Formatter("%(message)s"))
        root.addHandler(handler)
    root.setLevel(logging.INFO)
    root.propagate = False


__all__ = ["print_json", "print_text", "print_err", "emit", "show_progress"]
