"""One error format everywhere: argument errors, lwbc errors and internal errors are one line."""

from __future__ import annotations

import argparse

import pytest

from lwbc import __version__, cli
from lwbc.errors import LwbcError


def _run(argv, capsys):
    try:
        code = cli.main(argv)
    except SystemExit as stop:
        code = stop.code
    captured = capsys.readouterr()
    return code, captured.out, captured.err


@pytest.mark.parametrize("argv", [["bogus"], ["eval"], ["train", "teacher", "--out", "x", "--iterations", "many"],
                                  ["motion"], ["bench", "nothing"]])
def test_argument_errors_are_one_line_with_status_2(argv, capsys) -> None:
    """argparse's multi-line usage block is replaced by one ``lwbc: error:`` line."""
    code, _, err = _run(argv, capsys)
    assert code == 2 and err.count("\n") == 1 and err.startswith("lwbc: error: ") and "--help" in err


def test_version_is_printed(capsys) -> None:
    """``lwbc --version`` prints the package version."""
    code, out, _ = _run(["--version"], capsys)
    assert code == 0 and out.strip() == f"lwbc {__version__}"


def test_lwbc_errors_are_folded_to_one_line_without_colour_codes(monkeypatch, capsys) -> None:
    """A multi-line message with ANSI colours becomes one plain line."""
    def boom(args: argparse.Namespace) -> int:
        raise LwbcError("first line\n  \x1b[31msecond\x1b[0m line")

    parser = cli.build_parser()
    monkeypatch.setattr(cli, "build_parser", lambda: _with_handler(parser, boom))
    code, _, err = _run(["info"], capsys)
    assert code == 2 and err == "lwbc: error: first line second line\n"


def test_an_internal_error_names_its_log_file_and_keeps_the_traceback_there(monkeypatch, tmp_path, capsys) -> None:
    """A bug prints one line (status 1) and the traceback goes to a log file under LWBC_LOG_DIR."""
    def bug(args: argparse.Namespace) -> int:
        raise ZeroDivisionError("division by zero")

    monkeypatch.setenv("LWBC_LOG_DIR", str(tmp_path))
    parser = cli.build_parser()
    monkeypatch.setattr(cli, "build_parser", lambda: _with_handler(parser, bug))
    code, _, err = _run(["info"], capsys)
    assert code == 1 and err.count("\n") == 1 and "internal error: ZeroDivisionError" in err
    logs = list(tmp_path.glob("crash-*.log"))
    assert len(logs) == 1 and str(logs[0]) in err and "Traceback" in logs[0].read_text()


def _with_handler(parser: argparse.ArgumentParser, handler) -> argparse.ArgumentParser:
    for action in parser._subparsers._group_actions:  # the top-level command table
        action.choices["info"].set_defaults(handler=handler)
    return parser
