"""The ``lwbc`` command line: each subcommand parses its arguments and calls one ``run_*`` function.

One module per subcommand (``lwbc/cli/<command>.py``: ``register`` adds its parser, ``run_*`` does
the command); this package is the only place that parses arguments or prints, and no stage
imports it. Heavy modules are imported inside the handlers so ``lwbc --help`` and ``lwbc info``
stay fast. Every ``--json`` flag prints exactly one JSON object as the last line of stdout;
progress goes to stderr. Any :class:`~lwbc.errors.LwbcError` and any argument error is printed as
one line on stderr, exit status 2; an unexpected internal error prints one line naming the log
file that holds its traceback, exit status 1.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from lwbc import __version__
from lwbc.cli import (bench, compare, demo, eval, export, filmstrip, info, motion, replay, report, run, train,
                      training_report, tsne, view)
from lwbc.cli.output import print_json, show_progress
from lwbc.cli.parser import OneLineParser, one_line
from lwbc.errors import LwbcError

Handler = Callable[[argparse.Namespace], int]

COMMANDS = (info, demo, bench, export, eval, run, replay, filmstrip, view, training_report, report, compare, tsne,
            train, motion)
"""The subcommand modules, in the order ``lwbc --help`` lists them."""


def crash_log_dir() -> Path:
    """Where the full traceback of an unexpected error is written (``$LWBC_LOG_DIR`` or ~/.cache/lwbc/logs)."""
    return Path(os.environ.get("LWBC_LOG_DIR", Path.home() / ".cache" / "lwbc" / "logs"))


def report_internal_error(error: BaseException) -> Path | None:
    """Write the traceback of an unexpected error to a log file; returns its path (None if unwritable)."""
    import time
    import traceback

    try:
        folder = crash_log_dir()
        folder.mkdir(parents=True, exist_ok=True)
        path = folder / f"crash-{time.strftime('%Y%m%d-%H%M%S')}-{os.getpid()}.log"
        path.write_text(f"lwbc {__version__} {' '.join(sys.argv)}\n" + "".join(
            traceback.format_exception(type(error), error, error.__traceback__)))
        return path
    except OSError:
        return None


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser (exposed for tests and documentation)."""
    parser = OneLineParser(prog="lwbc", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"lwbc {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND", parser_class=OneLineParser)
    for command in COMMANDS:
        command.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``lwbc`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    show_progress()
    try:
        return int(args.handler(args) or 0)
    except LwbcError as error:
        print(f"lwbc: error: {one_line(error)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("lwbc: interrupted", file=sys.stderr)
        return 130
    except Exception as error:  # a bug, not bad input: one line here, the traceback in a log file
        log = report_internal_error(error)
        where = f"full traceback in {log}" if log else "the traceback could not be written"
        print(f"lwbc: internal error: {type(error).__name__}: {one_line(error)[:300]} ({where}; "
              "please report it)", file=sys.stderr)
        return 1


__all__ = ["COMMANDS", "OneLineParser", "build_parser", "crash_log_dir", "main", "one_line", "print_json",
           "report_internal_error"]


if __name__ == "__main__":
    sys.exit(main())
