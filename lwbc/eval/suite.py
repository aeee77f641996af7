"""Evaluation suite files: a strict TOML schema parsed into frozen dataclasses.

A suite says which episodes to run, under which perturbations, which metrics to compute and
whether to record MCAP files::

    format_version = 1
    name = "tracking"
    description = "every clip from its start under the paper's randomisation and pushes"

    [episodes]
    source = "clips"        # "clips": track library clips; "commands": students follow text commands
    clips = []              # clip names to run (empty: every clip of the library)
    commands = []           # [source = "commands"] the text commands
    start_clip = ""         # [source = "commands"] clip whose first frame is the start pose ("": the first)
    length_s = 0.0          # 0: each clip's own length; > 0: fixed length (the reference holds its last frame)
    seeds = 2               # randomisation draws per clip / command: episodes = items x seeds
    base_seed = 0           # simulator seed of the first batch of worlds
    max_worlds = 256        # worlds simulated together (larger suites run in several batches)

    [perturbations]
    randomization = true    # the paper's domain randomisation
    randomization_scale = 1.0
    pushes = true           # the paper's interval pushes
    push_scale = 1.0        # factor on the push velocity range
    push_interval_s = [10.0, 15.0]

    [metrics]
    names = ["success", "motion_quality"]

    [recording]
    mcap = false

Every key is optional except ``format_version`` and ``name``; an unknown key, a wrong type or
an out-of-range value raises :class:`~lwbc.errors.LwbcError` naming the file, the line where
the key sits, the key and the allowed keys or values.

Shipped suites live in the package (``lwbc/suites/<name>.toml``), so a suite name resolves the
same way from a source checkout and from an installed wheel; ``suites/`` at the repository root
holds identical user-facing copies (a test keeps the two in step).
"""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from lwbc.errors import LwbcError, choices_message

SUITE_FORMAT_VERSION = 1
SHIPPED_SUITES_DIR = Path(__file__).resolve().parent.parent / "suites"

REFERENCE_METRICS: tuple[str, ...] = (
    "motion_quality", "keypoint_error_mm", "root_keypoint_error_mm", "joint_error_rad",
    "velocity_error_m_per_s", "acceleration_error_m_per_s2",
)
"""Metrics that compare against a reference motion (clip episodes only)."""
METRIC_NAMES: tuple[str, ...] = ("success", "stability", *REFERENCE_METRICS, "jerk_m_per_s3", "foot_sliding_m_per_s")
SOURCES: tuple[str, ...] = ("clips", "commands")


@dataclass(frozen=True)
class EpisodesCfg:
    """Which episodes a suite runs."""

    source: str = "clips"
    """``clips`` (track library clips from their start) or ``commands`` (students follow text commands)."""
    clips: tuple[str, ...] = ()
    """Clip names to run; empty runs every clip of the library."""
    commands: tuple[str, ...] = ()
    """Text commands of a ``commands`` suite."""
    start_clip: str = ""
    """``commands`` suites: the clip whose first frame is the start pose (empty: the first clip)."""
    length_s: float = 0.0
    """Episode length; 0 runs each clip to its end (``clips`` only)."""
    seeds: int = 1
    """Randomisation draws per clip or command."""
    base_seed: int = 0
    """Simulator seed of the first batch of worlds (batch k uses base_seed + k)."""
    max_worlds: int = 256
    """Worlds simulated together."""


@dataclass(frozen=True)
class PerturbationsCfg:
    """Randomisation and pushes during the episodes."""

    randomization: bool = True
    randomization_scale: float = 1.0
    """Factor on every randomisation range's half-width."""
    pushes: bool = True
    push_scale: float = 1.0
    """Factor on the push velocity range (the paper: [-1, 1] m/s in x and y)."""
    push_interval_s: tuple[float, float] = (10.0, 15.0)
    """Time between pushes (the paper: 10-15 s)."""


@dataclass(frozen=True)
class MetricsCfg:
    """What to compute for every episode."""

    names: tuple[str, ...] = ("success", "motion_quality", "keypoint_error_mm", "root_keypoint_error_mm",
                              "joint_error_rad")


@dataclass(frozen=True)
class RecordingCfg:
    """What to record besides the metrics."""

    mcap: bool = False
    """Write one MCAP file per episode, ``<out>/mcap/<policy>/<clip>_seed<k>.mcap`` (joint state, base
    pose, targets, command, latent, reference keypoints)."""


@dataclass(frozen=True)
class SuiteCfg:
    """A parsed suite file."""

    name: str
    description: str = ""
    format_version: int = SUITE_FORMAT_VERSION
    episodes: EpisodesCfg = field(default_factory=EpisodesCfg)
    perturbations: PerturbationsCfg = field(default_factory=PerturbationsCfg)
    metrics: MetricsCfg = field(default_factory=MetricsCfg)
    recording: RecordingCfg = field(default_factory=RecordingCfg)
    source_path: str = ""
    """The file it was read from (empty when built in code)."""

    def __post_init__(self) -> None:
        where = self.source_path or "suite"
        ep, pert = self.episodes, self.perturbations
        if self.format_version != SUITE_FORMAT_VERSION:
            raise LwbcError(f"{where}: suite format_version {self.format_version} is not supported; "
                            f"this lwbc reads format_version {SUITE_FORMAT_VERSION}")
        if ep.source not in SOURCES:
            raise LwbcError(f"{where}: [episodes] source: " + choices_message("source", ep.source, SOURCES))
        for name in self.metrics.names:
            if name not in METRIC_NAMES:
                raise LwbcError(f"{where}: [metrics] names: " + choices_message("metric", name, METRIC_NAMES))
        if ep.seeds < 1 or ep.max_worlds < 1 or ep.base_seed < 0:
            raise LwbcError(f"{where}: [episodes] seeds and max_worlds must be >= 1 and base_seed >= 0")
        if not (ep.length_s >= 0 and math.isfinite(ep.length_s)):
            raise LwbcError(f"{where}: [episodes] length_s must be >= 0 (0: the clip's length), got {ep.length_s}")
        if ep.source == "commands":
            if ep.length_s <= 0:
                raise LwbcError(f"{where}: a 'commands' suite needs length_s > 0 (there is no clip to end it)")
            bad = [m for m in self.metrics.names if m in REFERENCE_METRICS]
            if bad:
                raise LwbcError(f"{where}: metric(s) {', '.join(bad)} need a reference clip; a 'commands' "
                                f"suite can compute: {', '.join(m for m in METRIC_NAMES if m not in REFERENCE_METRICS)}")
        if min(pert.randomization_scale, pert.push_scale) < 0:
            raise LwbcError(f"{where}: [perturbations] randomization_scale and push_scale must be >= 0")
        low, high = pert.push_interval_s
        if not 0 < low <= high:
            raise LwbcError(f"{where}: [perturbations] push_interval_s must be [low, high] with 0 < low <= high, "
                            f"got {list(pert.push_interval_s)}")


_TABLES: dict[str, type] = {"episodes": EpisodesCfg, "perturbations": PerturbationsCfg, "metrics": MetricsCfg,
                            "recording": RecordingCfg}
_TOP_KEYS: tuple[str, ...] = ("format_version", "name", "description", *_TABLES)


def _line_of(text: str, key: str, table: str | None) -> str:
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


def _convert(value: Any, annotation: str, where: str) -> Any:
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
    raise AssertionError(f"no converter for {annotation}")  # a schema field without a converter


def _table(cls: type, data: Any, table: str, path: str, text: str) -> Any:
    if not isinstance(data, dict):
        raise LwbcError(f"{path}: {_line_of(text, table, None)}'{table}' must be a table ([{table}])")
    allowed = [f.name for f in fields(cls)]
    kw = {}
    for key, value in data.items():
        if key not in allowed:
            raise LwbcError(f"{path}: {_line_of(text, key, table)}unknown key '{key}' in [{table}]; "
                            f"allowed keys: {', '.join(allowed)}")
        annotation = next(f.type for f in fields(cls) if f.name == key)
        kw[key] = _convert(value, str(annotation), f"{path}: {_line_of(text, key, table)}[{table}] {key}")
    return cls(**kw)


def parse_suite(text: str, path: str = "<suite>") -> SuiteCfg:
    """Parse and validate suite TOML ``text``; errors name ``path``."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise LwbcError(f"{path}: not valid TOML ({err})") from err
    for key in data:
        if key not in _TOP_KEYS:
            raise LwbcError(f"{path}: {_line_of(text, key, None) or _line_of(text, key, '')}unknown top-level "
                            f"key '{key}'; allowed keys: {', '.join(_TOP_KEYS)}")
    for key in ("format_version", "name"):
        if key not in data:
            raise LwbcError(f"{path}: missing required key '{key}'")
    kw: dict[str, Any] = {
        "format_version": _convert(data["format_version"], "int", f"{path}: format_version"),
        "name": _convert(data["name"], "str", f"{path}: name"),
        "description": _convert(data.get("description", ""), "str", f"{path}: description"),
        "source_path": path,
    }
    for table, cls in _TABLES.items():
        if table in data:
            kw[table] = _table(cls, data[table], table, path, text)
    return SuiteCfg(**kw)


def shipped_suite_names() -> list[str]:
    """Names of the suites shipped with the package."""
    return sorted(p.stem for p in SHIPPED_SUITES_DIR.glob("*.toml"))


def resolve_suite_path(suite: str) -> Path:
    """A suite file path, or the name of a shipped suite (``lwbc/suites/<name>.toml``)."""
    path = Path(suite)
    if path.is_file():
        return path
    shipped = SHIPPED_SUITES_DIR / f"{suite}.toml"
    if "/" not in suite and not suite.endswith(".toml") and shipped.is_file():
        return shipped
    raise LwbcError(f"{suite}: no such suite file; shipped suites: {', '.join(shipped_suite_names()) or 'none'}")


def load_suite(suite: str) -> SuiteCfg:
    """Read and validate a suite given as a path or a shipped name."""
    path = resolve_suite_path(suite)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise LwbcError(f"{path}: cannot read the suite file ({err})") from err
    return parse_suite(text, str(path))


__all__ = [
    "SUITE_FORMAT_VERSION", "SHIPPED_SUITES_DIR", "METRIC_NAMES", "REFERENCE_METRICS", "SOURCES",
    "EpisodesCfg", "PerturbationsCfg", "MetricsCfg", "RecordingCfg", "SuiteCfg", "parse_suite",
    "load_suite", "resolve_suite_path", "shipped_suite_names",
]
