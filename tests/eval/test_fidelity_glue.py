"""Command fidelity glue: family resolution, reference signatures of clips, rows and the report table."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from clipfactory import make_clip

from lwbc.errors import LwbcError
from lwbc.eval import command_fidelity as C
from lwbc.eval.fidelity import FAMILIES


@pytest.fixture(scope="module")
def clips() -> list:
    """G1 clips named like built-in ones: standing, and walking forward at 1 m/s."""
    stand = make_clip("stand_still", "easy", 3.0, 0.0, 0.0)
    walk = make_clip("walk_forward", "easy", 3.0, 0.0, 0.0, walk_m_per_s=1.0)
    return [type(stand)(**{**stand.__dict__, "captions": ("a person stands still",)}),
            type(walk)(**{**walk.__dict__, "captions": ("a person walks forward",)})]


def fake_encoder(texts: list[str]) -> np.ndarray:
    """Bag of words over a tiny vocabulary: 'walk' texts point one way, 'stand' texts another."""
    vocab = ("walk", "stand", "still", "forward", "ahead")
    return np.array([[float(w in t.lower()) for w in vocab] for t in texts]) + 1e-3


def test_given_family_wins_and_is_validated(clips: list) -> None:
    """An explicit family is used as given; a misspelt one is refused with the valid names."""
    assert C.resolve_family("anything", "turn_left", clips, None)["family_source"] == "given"
    with pytest.raises(LwbcError, match="unknown command family"):
        C.resolve_family("anything", "turn_lft", clips, None)


def test_exact_caption_takes_its_clip_family(clips: list) -> None:
    """A training caption (any case or spacing) needs no embedding."""
    got = C.resolve_family("  A person  walks forward ", None, clips, None)
    assert got["family"] == "walk_forward" and got["family_source"] == "caption"


def test_nearest_caption_in_embedding_space(clips: list) -> None:
    """An unseen text takes the family of the caption nearest in the encoder's space."""
    got = C.resolve_family("walk ahead to the door", None, clips, fake_encoder)
    assert got["family"] == "walk_forward" and got["family_source"] == "nearest_caption"
    assert got["family_caption"] == "a person walks forward" and 0 < got["family_similarity"] <= 1


def test_clip_signature_holds_the_last_frame(clips: list) -> None:
    """A span longer than the clip keeps the clip's travel (its last frame held), over the longer time."""
    walk = clips[1]
    full = C.clip_signature(walk, walk.num_frames, 0.02)
    longer = C.clip_signature(walk, 2 * walk.num_frames, 0.02)
    assert longer.travel_fwd_m == pytest.approx(full.travel_fwd_m) and longer.duration_s > 1.9 * full.duration_s


def test_reference_scores_walking_and_standing(clips: list) -> None:
    """Against the library's own walking clip a standing span fails walk_forward; the walk passes."""
    refs = C.ReferenceSignatures(clips)
    walk, stand = (C.clip_signature(c, 100, 0.02) for c in (clips[1], clips[0]))
    assert refs.score("walk_forward", walk, 100, 0.02).passed
    assert not refs.score("walk_forward", stand, 100, 0.02).passed
    assert refs.score("turn_left", stand, 100, 0.02) is None  # no turn_left clip in this library


def test_fidelity_values_are_nan_without_reference() -> None:
    """No reference clip: every fidelity value is NaN (aggregates drop it) rather than a made-up score."""
    checks = FAMILIES["turn_left"].checks
    values = C.fidelity_values(None, checks)
    assert set(values) == set(C.metric_names("turn_left")) and all(math.isnan(v) for v in values.values())


def test_fidelity_table_aggregates_per_experiment_and_category() -> None:
    """The report table shows mean [CI] of fidelity and pass rate per policy, experiment and category."""
    rows = pd.DataFrame([
        {"policy": "p", "experiment": "generalization", "category": "similar", "episode": f"e{i}",
         "metric": m, "value": v}
        for i, (f, ok) in enumerate([(1.0, 1.0), (0.5, 0.0)])
        for m, v in (("command_fidelity", f), ("command_fidelity_pass", ok), ("motion_quality", 0.3))])
    table = C.fidelity_table(rows)
    assert table is not None and len(table) == 1
    row = table.iloc[0]
    assert row["episodes"] == 2 and row["command fidelity"].startswith("75.0 %")
    assert row["passed all checks"].startswith("50.0 %")
    assert C.fidelity_table(rows[rows["metric"] == "motion_quality"]) is None
