"""argparse with lwbc's error format, and the folding of any message to one line."""

from __future__ import annotations

import argparse
import re
from typing import NoReturn

_ANSI = re.compile(r"\x1b\[[0-9;]*[A-Za-z]")


def one_line(text: object) -> str:
    """A message as one line: colour codes removed, line breaks and runs of spaces folded."""
    return " ".join(_ANSI.sub("", str(text)).split())


class OneLineParser(argparse.ArgumentParser):
    """argparse with lwbc's error format: one ``lwbc: error: ...`` line naming the command's
    ``--help``, exit status 2 (argparse prints the whole usage block first)."""

    def error(self, message: str) -> NoReturn:
        """Print one line and exit 2."""
        self.exit(2, f"lwbc: error: {self.prog}: {one_line(message)} (see {self.prog} --help)\n")


__all__ = ["OneLineParser", "one_line"]
