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
    push_interval_s = [1.0, 2.0]  # drawn after each push; the schedule runs on through resets

    [metrics]
    names = ["success", "motion_quality"]

    [recording]
    mcap = false

    # paper experiments (lwbc.eval.experiments): a table that is present runs after the episodes
    [generalization]        # unseen commands: [category, expected_clip, text(, family)] rows, length_s, seeds,
                            # perturbed
    [commands]              # every training caption against its own clip: clips, captions_per_clip,
                            # max_length_s, seeds, perturbed
    [interpolation]         # command_a, command_b, alphas, start_clip, length_s, seeds, perturbed, family_a, family_b
    [latent]                # commands ([category, text]), mirrors ([text, text]), start_clip, length_s,
                            # seeds, standing_s, neighbors, perturbed
    [transitions]           # sequences (lists of commands), hold_s, window_s, start_clip, seeds, perturbed,
                            # families (lists parallel to sequences)
    [stability]             # clips, length_s, seeds, perturbed (default true: the [perturbations] above)

Every key is optional except ``format_version`` and ``name``; an unknown key, a wrong type or
an out-of-range value raises :class:`~lwbc.errors.LwbcError` naming the file, the line where
the key sits, the key and the allowed keys or values.

Shipped suites live in the package (``lwbc/suites/<name>.toml``), so a suite name resolves the
same way from a source checkout and from an installed wheel; ``suites/`` at the repository root
holds identical user-facing copies (a test keeps the two in step).
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from lwbc.errors import LwbcError, choices_message
from lwbc.eval.strict_toml import convert_value, line_of, read_table
from lwbc.eval.experiment_tables import (
    GENERALIZATION_CATEGORIES, CommandsCfg, GeneralizationCfg, InterpolationCfg, LatentCfg, StabilityCfg,
    TransitionsCfg,
)

SUITE_FORMAT_VERSION = 1
SHIPPED_SUITES_DIR = Path(__file__).resolve().parent.parent / "suites"

REFERENCE_METRICS: tuple[str, ...] = (
    "motion_quality", "motion_quality_clip", "motion_quality_keypoint", "motion_quality_joint",
    "keypoint_error_mm", "keypoint_error_max_mm", "root_keypoint_error_mm", "local_keypoint_error_mm", "hand_error_mm", "foot_error_mm", "root_pos_error_m",
    "root_pos_error_max_m",
    "root_yaw_error_deg", "root_yaw_error_max_deg", "root_velocity_error_m_per_s", "travel_ratio",
    "final_yaw_error_deg", "joint_error_rad", "leg_joint_error_rad", "arm_joint_error_rad", "wrist_joint_error_rad",
    "velocity_error_m_per_s", "acceleration_error_m_per_s2", "ref_single_support_share", "ref_touchdowns_per_s",
    "contact_agreement",
)
"""Metrics that compare against a reference motion (clip episodes only)."""
METRIC_NAMES: tuple[str, ...] = ("success", "stability", *REFERENCE_METRICS, "jerk_m_per_s3", "foot_sliding_m_per_s",
                                 "single_support_share", "touchdowns_per_s", "push_count")
"""Every metric a suite may name (:func:`lwbc.eval.episode.episode_metrics` computes each)."""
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
    push_interval_s: tuple[float, float] = (1.0, 2.0)
    """Time between pushes, drawn anew after each (the paper trains with 10-15 s; built-in clips are
    8 s or shorter, so evaluation pushes every 1-2 s: every episode of 2 s or more is pushed)."""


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
    generalization: GeneralizationCfg | None = None
    commands: CommandsCfg | None = None
    interpolation: InterpolationCfg | None = None
    latent: LatentCfg | None = None
    transitions: TransitionsCfg | None = None
    stability: StabilityCfg | None = None
    """Paper experiments: a table present in the file runs that experiment after the episodes."""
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
        self._check_limits(where)
        if min(pert.randomization_scale, pert.push_scale) < 0:
            raise LwbcError(f"{where}: [perturbations] randomization_scale and push_scale must be >= 0")
        low, high = pert.push_interval_s
        if not 0 < low <= high:
            raise LwbcError(f"{where}: [perturbations] push_interval_s must be [low, high] with 0 < low <= high, "
                            f"got {list(pert.push_interval_s)}")
        self._check_experiments(where)

    def clip_references(self) -> list[tuple[str, str]]:
        """Every clip name the suite refers to, as ``(where, name)`` pairs (start poses, clip lists)."""
        refs = [("[episodes] clips", c) for c in self.episodes.clips]
        if self.episodes.start_clip:
            refs.append(("[episodes] start_clip", self.episodes.start_clip))
        for table in EXPERIMENT_TABLES:
            section = getattr(self, table)
            if section is None:
                continue
            if getattr(section, "start_clip", ""):
                refs.append((f"[{table}] start_clip", section.start_clip))
            if table in ("stability", "commands"):
                refs += [(f"[{table}] clips", c) for c in section.clips]
        return refs

    def check_clips(self, names: list[str]) -> None:
        """Raise before any episode runs when a referenced clip is not in the motion library."""
        where = self.source_path or self.name
        for ref, name in self.clip_references():
            if name not in names:
                shown = ", ".join(names[:20]) + (" ..." if len(names) > 20 else "")
                raise LwbcError(f"{where}: {ref}: clip {name!r} is not in the motion library; clips: {shown}")

    def _check_limits(self, where: str) -> None:
        """Counts and durations within :mod:`lwbc.limits` (checked before any episode runs)."""
        from lwbc import limits as LIM

        ep = self.episodes
        LIM.check_limit(f"{where}: [episodes] seeds", ep.seeds, LIM.MAX_SEEDS)
        LIM.check_limit(f"{where}: [episodes] max_worlds", ep.max_worlds, LIM.MAX_WORLDS)
        LIM.check_limit(f"{where}: [episodes] length_s", ep.length_s, LIM.MAX_EPISODE_S)
        items = len(ep.clips or ()) or len(ep.commands or ()) or 1
        LIM.check_limit(f"{where}: episodes planned ([episodes] items x seeds)", items * ep.seeds, LIM.MAX_EPISODES)
        for table in EXPERIMENT_TABLES:
            section = getattr(self, table)
            if section is None:
                continue
            LIM.check_limit(f"{where}: [{table}] seeds", section.seeds, LIM.MAX_SEEDS)
            for key in ("length_s", "hold_s", "window_s", "standing_s", "max_length_s"):
                if hasattr(section, key):
                    LIM.check_limit(f"{where}: [{table}] {key}", getattr(section, key), LIM.MAX_EPISODE_S)

    def _check_experiments(self, where: str) -> None:
        for table in EXPERIMENT_TABLES:
            section = getattr(self, table)
            if section is None:
                continue
            if section.seeds < 1:
                raise LwbcError(f"{where}: [{table}] seeds must be >= 1, got {section.seeds}")
            for key in ("length_s", "hold_s", "window_s", "standing_s", "max_length_s"):
                value = getattr(section, key, 1.0)
                if not (value > 0 and math.isfinite(value)):
                    raise LwbcError(f"{where}: [{table}] {key} must be > 0, got {value}")
        gen, lat, tra, interp = self.generalization, self.latent, self.transitions, self.interpolation
        if self.commands is not None and self.commands.captions_per_clip < 0:
            raise LwbcError(f"{where}: [commands] captions_per_clip must be >= 0 (0: all), "
                            f"got {self.commands.captions_per_clip}")
        if gen is not None:
            for row in gen.commands:
                if len(row) not in (3, 4):
                    raise LwbcError(f"{where}: [generalization] commands: each row is [category, expected_clip, "
                                    f"text] or [category, expected_clip, text, family], got {list(row)}")
                category, text = row[0], row[2]
                if category not in GENERALIZATION_CATEGORIES:
                    raise LwbcError(f"{where}: [generalization] commands: " + choices_message(
                        "category", category, GENERALIZATION_CATEGORIES) + f" (command {text!r})")
        if interp is not None and (not interp.alphas or not all(0.0 <= a <= 1.0 for a in interp.alphas)):
            raise LwbcError(f"{where}: [interpolation] alphas must be a non-empty list of numbers in [0, 1], "
                            f"got {list(interp.alphas)}")
        if lat is not None:
            texts = [t for _, t in lat.commands]
            for pair in lat.mirrors:
                for text in pair:
                    if text not in texts:
                        raise LwbcError(f"{where}: [latent] mirrors: {text!r} is not one of the [latent] commands")
            if lat.neighbors < 1:
                raise LwbcError(f"{where}: [latent] neighbors must be >= 1, got {lat.neighbors}")
        if tra is not None and any(not seq for seq in tra.sequences):
            raise LwbcError(f"{where}: [transitions] sequences: every sequence needs at least one command")
        if tra is not None and tra.families and [len(f) for f in tra.families] != [len(s) for s in tra.sequences]:
            raise LwbcError(f"{where}: [transitions] families: one list per sequence, one family per command (sequence "
                            f"lengths {[len(s) for s in tra.sequences]}, got {[len(f) for f in tra.families]})")


EXPERIMENT_TABLES: tuple[str, ...] = ("generalization", "commands", "interpolation", "latent", "transitions", "stability")
"""Suite tables of the paper experiments, in the order they run."""
_TABLES: dict[str, type] = {"episodes": EpisodesCfg, "perturbations": PerturbationsCfg, "metrics": MetricsCfg,
                            "recording": RecordingCfg, "generalization": GeneralizationCfg, "commands": CommandsCfg,
                            "interpolation": InterpolationCfg, "latent": LatentCfg, "transitions": TransitionsCfg,
                            "stability": StabilityCfg}
_TOP_KEYS: tuple[str, ...] = ("format_version", "name", "description", *_TABLES)


def parse_suite(text: str, path: str = "<suite>") -> SuiteCfg:
    """Parse and validate suite TOML ``text``; errors name ``path``."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise LwbcError(f"{path}: not valid TOML ({err})") from err
    for key in data:
        if key not in _TOP_KEYS:
            raise LwbcError(f"{path}: {line_of(text, key, None) or line_of(text, key, '')}unknown top-level "
                            f"key '{key}'; allowed keys: {', '.join(_TOP_KEYS)}")
    for key in ("format_version", "name"):
        if key not in data:
            raise LwbcError(f"{path}: missing required key '{key}'")
    kw: dict[str, Any] = {
        "format_version": convert_value(data["format_version"], "int", f"{path}: format_version"),
        "name": convert_value(data["name"], "str", f"{path}: name"),
        "description": convert_value(data.get("description", ""), "str", f"{path}: description"),
        "source_path": path,
    }
    for table, cls in _TABLES.items():
        if table in data:
            kw[table] = read_table(cls, data[table], table, path, text)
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
    "EpisodesCfg", "PerturbationsCfg", "MetricsCfg", "RecordingCfg", "GeneralizationCfg", "CommandsCfg", "InterpolationCfg",
    "LatentCfg", "TransitionsCfg", "StabilityCfg", "GENERALIZATION_CATEGORIES", "EXPERIMENT_TABLES", "SuiteCfg",
    "parse_suite", "load_suite", "resolve_suite_path", "shipped_suite_names",
]
