"""Timed command plans: the ``(Text Command): (Duration in Seconds)`` format of the paper's LLM planner.

One command per line; the *last* colon separates the text from the duration, so a command may
itself contain colons. Parentheses around either part are optional, as are quotes around the
whole line (LLMs often quote each item) and a leading list bullet (``-``, ``*``, ``•``). The
duration may carry a seconds unit (``4``, ``4.0``, ``4.0s``, ``4 sec``, ``4 seconds``). Blank
lines and lines starting with ``#`` are skipped. Example::

    A person walks forward briskly then stops: 4.0
    (A man waves his right hand): (5.0)
    [turn_left] spin to face the door: 3

A bracketed prefix ``[family]`` names the command's family for command fidelity
(:data:`lwbc.eval.fidelity.FAMILIES`); without it ``lwbc run`` infers the family from the text
(:func:`lwbc.eval.command_fidelity.resolve_family`). The family is not part of the text the
policy reads.

Commands run back to back without resets: command ``i`` is active on ``[start_i, start_i +
duration_i)`` of simulated time. Any malformed line raises one :class:`LwbcError` naming the
source and the line number.
"""

from __future__ import annotations

import logging
import math
import re
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

import numpy as np

from lwbc.errors import LwbcError

log = logging.getLogger(__name__)

PLAN_FORMAT = "'<text command>: <seconds>' (e.g. 'A man waves his right hand: 5.0')"
_QUOTES = {'"': '"', "'": "'", "\u201c": "\u201d", "\u2018": "\u2019"}
_BULLET = re.compile(r"^(?:[-*\u2022])\s+")
_FAMILY = re.compile(r"^\[\s*([A-Za-z0-9_]+)\s*\]\s*")
_DURATION = re.compile(r"^\(?\s*([+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)\s*(?:s|sec|secs|seconds?)?\s*\)?$",
                       re.IGNORECASE)


@dataclass(frozen=True)
class PlanCommand:
    """One timed command of a plan."""

    text: str
    """The command given to the text encoder."""
    duration_s: float
    """How long the command is held (simulated seconds, > 0)."""
    line: int
    """1-based line of the plan it came from."""
    family: str = ""
    """Command family named by a ``[family]`` prefix ("": inferred from the text)."""

    def __post_init__(self) -> None:
        if not self.text.strip():
            raise LwbcError(f"plan line {self.line}: empty command text")
        if not (math.isfinite(self.duration_s) and self.duration_s > 0):
            raise LwbcError(f"plan line {self.line}: duration must be a positive number of seconds, "
                            f"got {self.duration_s!r}")


@dataclass(frozen=True)
class Plan:
    """A sequence of timed commands, executed back to back."""

    commands: tuple[PlanCommand, ...]
    """The commands in execution order (at least one)."""
    source: str = "<plan>"
    """Where the plan was read from (file path or ``<stdin>``), for messages and metadata."""

    def __post_init__(self) -> None:
        if not self.commands:
            raise LwbcError(f"{self.source}: the plan has no commands; expected lines like {PLAN_FORMAT}")
        from lwbc import limits as LIM

        LIM.check_limit(f"{self.source}: total duration (s)", self.duration_s, LIM.MAX_PLAN_S)

    @property
    def duration_s(self) -> float:
        """Total duration of the plan."""
        return float(sum(c.duration_s for c in self.commands))

    @property
    def start_times_s(self) -> np.ndarray:
        """(K,) start time of every command."""
        return np.concatenate([[0.0], np.cumsum([c.duration_s for c in self.commands])[:-1]])

    def command_index_at(self, time_s: np.ndarray | float) -> np.ndarray:
        """Index of the command active at each time (times past the end map to the last command)."""
        idx = np.searchsorted(self.start_times_s, np.asarray(time_s, np.float64), side="right") - 1
        return np.clip(idx, 0, len(self.commands) - 1)

    def to_dict(self) -> dict[str, object]:
        """JSON-ready form (stored in rollout metadata)."""
        return {"source": self.source,
                "commands": [{"text": c.text, "duration_s": c.duration_s, "line": c.line,
                              **({"family": c.family} if c.family else {})} for c in self.commands]}


def _strip_quotes(text: str) -> str:
    if len(text) >= 2 and _QUOTES.get(text[0]) == text[-1]:
        return text[1:-1].strip()
    return text


def _strip_parens(text: str) -> str:
    """Drop one pair of parentheses enclosing all of ``text`` ("(a) and (b)" keeps its own)."""
    if not (text.startswith("(") and text.endswith(")")):
        return text
    depth = 0
    for ch in text[1:-1]:
        depth += (ch == "(") - (ch == ")")
        if depth < 0:
            return text
    return text[1:-1].strip() if depth == 0 else text


def parse_plan_line(line: str, number: int, source: str = "<plan>") -> PlanCommand | None:
    """One plan line as a command, or None for a blank or ``#`` comment line."""
    body = line.strip()
    if not body or body.startswith("#"):
        return None
    body = _strip_quotes(_BULLET.sub("", body))
    where = f"{source}:{number}"
    if ":" not in body:
        raise LwbcError(f"{where}: no ':' between command and duration in {line.strip()!r}; "
                        f"expected {PLAN_FORMAT}")
    text_part, duration_part = body.rsplit(":", 1)
    text_part = text_part.strip()
    family = _FAMILY.match(text_part)
    if family:
        text_part = text_part[family.end():]
    # A quote may close the text before the colon ('"walk": 4.0') rather than the whole line.
    text = _strip_parens(_strip_quotes(text_part.strip()))
    match = _DURATION.match(duration_part.strip())
    if not match:
        raise LwbcError(f"{where}: duration {duration_part.strip()!r} is not a number of seconds; "
                        f"expected {PLAN_FORMAT}")
    duration_s = float(match.group(1))
    if not text.strip():
        raise LwbcError(f"{where}: empty command text before ':'; expected {PLAN_FORMAT}")
    if not (math.isfinite(duration_s) and duration_s > 0):
        raise LwbcError(f"{where}: duration must be positive, got {duration_s:g} s")
    from lwbc import limits as LIM

    LIM.check_limit(f"{where}: duration (s)", duration_s, LIM.MAX_PLAN_S)
    LIM.check_limit(f"{where}: command length (characters)", len(text), LIM.MAX_TEXT_CHARS)
    return PlanCommand(text=text, duration_s=duration_s, line=number, family=family.group(1) if family else "")


def parse_plan(text: str, source: str = "<plan>") -> Plan:
    """Parse a whole plan (see the module docstring for the format)."""
    commands = []
    for number, line in enumerate(text.splitlines(), start=1):
        command = parse_plan_line(line, number, source)
        if command is not None:
            commands.append(command)
    return Plan(commands=tuple(commands), source=source)


def read_plan(path: str, stdin: TextIO | None = None) -> Plan:
    """Read a plan file, or standard input when ``path`` is ``-``."""
    if path == "-":
        stream = stdin if stdin is not None else sys.stdin
        return parse_plan(stream.read(), "<stdin>")
    file = Path(path)
    if not file.is_file():
        raise LwbcError(f"{path}: plan file not found (give a file of lines {PLAN_FORMAT}, or '-' for stdin)")
    try:
        content = file.read_text(encoding="utf-8")
    except UnicodeDecodeError as err:
        raise LwbcError(f"{path}: plan file is not UTF-8 text ({err.reason} at byte {err.start})") from err
    return parse_plan(content, str(path))


class PlanProgress:
    """Progress of a plan being run, as lines in the progress log (stderr under ``lwbc run``) or on
    ``stream``, never more than one a second.

    A line is printed when the run starts, when a new command becomes active (or, for commands
    shorter than ``min_interval_s`` of wall time, at the next second with the command then active)
    and every ``heartbeat_s`` of wall time during a long command; each names the simulated time,
    the active command and the simulation speed.
    """

    def __init__(self, plan: Plan, stream: TextIO | None = None, min_interval_s: float = 1.0,
                 heartbeat_s: float = 10.0, clock: Callable[[], float] = time.monotonic) -> None:
        self.plan, self.stream, self.clock = plan, stream, clock
        self.min_interval_s, self.heartbeat_s = min_interval_s, heartbeat_s
        self._started = clock()
        self._last_wall: float | None = None
        self._last_command = -1

    def update(self, time_s: float, command_index: int) -> None:
        """Called every control step with the simulated time and the active command's index."""
        now = self.clock()
        since = None if self._last_wall is None else now - self._last_wall
        due = since is None or since >= self.heartbeat_s or (command_index != self._last_command
                                                             and since >= self.min_interval_s)
        if not due:
            return
        command = self.plan.commands[command_index]
        text = command.text if len(command.text) <= 60 else command.text[:57] + "..."
        elapsed = now - self._started
        speed = f", {time_s / elapsed:.2f} simulated s per s" if elapsed > 0 and time_s > 0 else ""
        line = (f"run {time_s:.1f}/{self.plan.duration_s:.1f} s: command {command_index + 1}/{len(self.plan.commands)} "
                f"{text!r}{speed}")
        if self.stream is None:
            log.info(line)
        else:
            self.stream.write(line + "\n")
            self.stream.flush()
        self._last_wall, self._last_command = now, command_index


__all__ = ["PLAN_FORMAT", "Plan", "PlanCommand", "PlanProgress", "parse_plan", "parse_plan_line", "read_plan"]
