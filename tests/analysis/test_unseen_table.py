"""The unseen-command behaviour table: retrieval, fidelity and text placement per category, with CIs."""

from __future__ import annotations

import numpy as np
import pandas as pd

from lwbc.analysis.unseen import unseen_behaviour_table
from lwbc.eval.generalization import nearest_caption_families


def _rows(episodes: list[tuple[str, str, dict[str, float]]]) -> pd.DataFrame:
    out = []
    for i, (policy, category, values) in enumerate(episodes):
        out += [{"policy": policy, "experiment": "generalization", "category": category, "episode": f"gen:{i}",
                 "metric": m, "value": v} for m, v in values.items()]
    return pd.DataFrame(out)


def test_followed_when_placed_right_counts_only_the_right_placements() -> None:
    """Two commands placed right (one followed) and one placed wrong (followed): 50 %, not 67 %."""
    ok = {"motion_quality": 0.9, "retrieval_accuracy": 1.0, "command_fidelity_pass": 1.0, "text_family_match": 1.0}
    table = unseen_behaviour_table(_rows([
        ("cvae", "similar", ok), ("cvae", "similar", {**ok, "command_fidelity_pass": 0.0}),
        ("cvae", "similar", {**ok, "text_family_match": 0.0}),
        ("cvae", "different", {**ok, "retrieval_accuracy": 0.0})]))
    similar = table[table["category"] == "similar"].iloc[0]
    assert similar["episodes"] == 3
    assert similar["followed when placed right"].startswith("50.0 %")
    assert similar["command fidelity"].startswith("66.7 %") and similar["text placed right"].startswith("66.7 %")
    assert table["category"].tolist() == ["similar", "different"]
    assert table[table["category"] == "different"].iloc[0]["retrieval"].startswith("0.0 %")


def test_old_folders_without_the_new_metrics_show_n_a() -> None:
    """A folder written before text placement existed gives n/a there, numbers elsewhere; none without rows."""
    table = unseen_behaviour_table(_rows([("mlp", "moderate", {"motion_quality": 0.5, "retrieval_accuracy": 1.0})]))
    assert table.iloc[0]["text placed right"] == "n/a" and table.iloc[0]["motion quality"].startswith("50.0 %")
    assert unseen_behaviour_table(pd.DataFrame({"experiment": ["tracking"], "metric": ["success"]})) is None


def test_nearest_caption_family_is_by_cosine_not_by_length() -> None:
    """A long vector along a wrong caption loses to a short one along the right caption."""
    captions = np.array([[1.0, 0.0], [0.0, 10.0]])
    commands = np.array([[0.9, 0.1], [0.1, 0.2]])
    assert nearest_caption_families(commands, captions, ["turn_left", "walk_forward"]) == ["turn_left", "walk_forward"]
    assert nearest_caption_families(np.array([[1.0, 0.0]]), captions, ["walk_forward_slow", "x"]) == ["walk_forward"]
