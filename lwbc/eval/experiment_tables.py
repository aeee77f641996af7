"""The tables of a suite file that configure the paper experiments (``[generalization]``,
``[commands]``, ``[interpolation]``, ``[latent]``, ``[transitions]``, ``[stability]``), parsed by
:mod:`lwbc.eval.suite` and run by :mod:`lwbc.eval.experiments`."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class GeneralizationCfg:
    """``[generalization]``: unseen text commands scored against the clip a person would expect."""

    commands: tuple[tuple[str, ...], ...] = ()
    """``[category, expected_clip, text]`` or ``[category, expected_clip, text, family]`` rows; category is
    similar, moderate or different; the command family (:data:`lwbc.eval.fidelity.FAMILIES`) scores its
    command fidelity (default: the family of the expected clip)."""
    length_s: float = 4.0
    seeds: int = 1
    perturbed: bool = False
    """Apply the suite's ``[perturbations]`` (else none)."""


@dataclass(frozen=True)
class CommandsCfg:
    """``[commands]``: every training caption as a text-only command, scored against its own clip
    (:mod:`lwbc.eval.commands`)."""

    clips: tuple[str, ...] = ()
    """Clips whose captions run; empty: every clip of the library that has a caption."""
    captions_per_clip: int = 0
    """Run each clip's first this many captions (0: all)."""
    max_length_s: float = 10.0
    """An episode lasts its clip's duration, at most this long."""
    seeds: int = 1
    perturbed: bool = False
    """Apply the suite's ``[perturbations]`` (else none)."""


@dataclass(frozen=True)
class InterpolationCfg:
    """``[interpolation]``: blends between two commands in latent and in text-embedding space."""

    command_a: str = "a man walks forward briskly"
    command_b: str = "a person shuffles from left to right, then shuffles back to the left"
    alphas: tuple[float, ...] = (0.0, 0.25, 0.5, 0.75, 1.0)
    start_clip: str = ""
    """Clip whose first frame is the start pose ("": the first clip)."""
    length_s: float = 4.0
    seeds: int = 1
    perturbed: bool = False
    family_a: str = ""
    """Command family of ``command_a`` for the alpha = 0 episodes' command fidelity ("": inferred from the text)."""
    family_b: str = ""
    """Command family of ``command_b`` (alpha = 1)."""


@dataclass(frozen=True)
class LatentCfg:
    """``[latent]``: CVAE latent means collected per command, with category and mirror structure."""

    commands: tuple[tuple[str, str], ...] = ()
    """``[category, text]`` rows."""
    mirrors: tuple[tuple[str, str], ...] = ()
    """``[text, mirror text]`` pairs (both must be among ``commands``)."""
    start_clip: str = ""
    length_s: float = 3.0
    seeds: int = 2
    standing_s: float = 0.5
    """Initial phase treated as standing."""
    neighbors: int = 5
    """k of the k-NN category classifier."""
    perturbed: bool = False


@dataclass(frozen=True)
class TransitionsCfg:
    """``[transitions]``: command sequences without reset."""

    sequences: tuple[tuple[str, ...], ...] = ()
    """Each a list of commands, held ``hold_s`` each."""
    hold_s: float = 3.0
    window_s: float = 0.5
    """Half-width of the window around a switch."""
    start_clip: str = ""
    seeds: int = 1
    perturbed: bool = False
    families: tuple[tuple[str, ...], ...] = ()
    """Command family of every command, one list per sequence ("" or no lists: inferred from the text)."""


@dataclass(frozen=True)
class StabilityCfg:
    """``[stability]``: survival over long episodes under perturbations."""

    clips: tuple[str, ...] = ()
    """Clips to run (students follow each clip's first caption); empty: every clip."""
    length_s: float = 20.0
    seeds: int = 1
    perturbed: bool = True


GENERALIZATION_CATEGORIES: tuple[str, ...] = ("similar", "moderate", "different")


__all__ = ["GeneralizationCfg", "CommandsCfg", "InterpolationCfg", "LatentCfg", "TransitionsCfg", "StabilityCfg",
           "GENERALIZATION_CATEGORIES"]
