"""Strict TOML tables into frozen dataclasses: every key must be a field, every value of the field's
type; each error names the file, the line where the key sits and the key (used by suite files)."""

from __future__ import annotations

import re
from dataclasses import fields
from typing import Any

from lwbc.errors import LwbcError


def line_of(text: str, key: str, table: str | None) -> str:
    """'line N' of ``key = ...`` (inside ``[table]`` when given), or '' when it cannot be found."""
    current: str | None = None
    for number, line in enumerate(text.splitlines(), start=1):
        header = re.match(r"\s*\[\s*([^\]]+?)\s*\]", line)
        if header:
            current = header.group(1)
            if table is None and current == key:
                return f"line {number}, "
            continue
        if current == table and re.match(rf"\s*{re.escape(key)}\s*=", line):
            return f"line {number}, "
    return ""


def convert_value(value: Any, annotation: str, where: str) -> Any:
    """Check a TOML value against a field's annotation; return it in the dataclass's type."""
    def fail(expected: str) -> LwbcError:
        return LwbcError(f"{where} must be {expected}, got {type(value).__name__} {value!r}")

    if annotation == "bool":
        if not isinstance(value, bool):
            raise fail("true or false")
        return value
    if annotation == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            raise fail("an integer")
        return value
    if annotation == "float":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise fail("a number")
        return float(value)
    if annotation == "str":
        if not isinstance(value, str):
            raise fail("a string")
        return value
    if annotation == "tuple[str, ...]":
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            raise fail("a list of strings")
        return tuple(value)
    if annotation == "tuple[float, float]":
        if (not isinstance(value, list) or len(value) != 2
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)):
            raise fail("a list of two numbers")
        return (float(value[0]), float(value[1]))
    if annotation == "tuple[float, ...]":
        if not isinstance(value, list) or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                                  for v in value):
            raise fail("a list of numbers")
        return tuple(float(v) for v in value)
    rows = re.fullmatch(r"tuple\[tuple\[(str(?:, str)*)(, \.\.\.)?\], \.\.\.\]", annotation)
    if rows:
        width = None if rows.group(2) else rows.group(1).count("str")
        shape = "lists of strings" if width is None else f"lists of {width} strings"
        if not isinstance(value, list) or not all(
                isinstance(row, list) and (width is None or len(row) == width) and all(isinstance(v, str) for v in row)
                for row in value):
            raise fail(f"a list of {shape}")
        return tuple(tuple(row) for row in value)
    raise AssertionError(f"no converter for {annotation}")  # a schema field without a converter


def read_table(cls: type, data: Any, table: str, path: str, text: str) -> Any:
    """``data`` (the TOML table ``[table]`` of the file ``path`` whose text is ``text``) as a ``cls``
    dataclass: every key known, every value of its field's type; errors name the file, line and key."""
    if not isinstance(data, dict):
        raise LwbcError(f"{path}: {line_of(text, table, None)}'{table}' must be a table ([{table}])")
    allowed = [f.name for f in fields(cls)]
    kw = {}
    for key, value in data.items():
        if key not in allowed:
            raise LwbcError(f"{path}: {line_of(text, key, table)}unknown key '{key}' in [{table}]; "
                            f"allowed keys: {', '.join(allowed)}")
        annotation = next(f.type for f in fields(cls) if f.name == key)
        kw[key] = convert_value(value, str(annotation), f"{path}: {line_of(text, key, table)}[{table}] {key}")
    return cls(**kw)


__all__ = ["line_of", "convert_value", "read_table"]
