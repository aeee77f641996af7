"""Unseen commands per category: motion quality next to what the robot did and where the encoder put the text.

The paper's unseen-command table reports motion quality only, which a robot standing still scores
well on. :func:`unseen_behaviour_table` puts beside it, per policy and category (similar, moderate,
different), the rates that say whether the command was followed:

- **retrieval**: the library clip whose motion descriptor is nearest the rollout's is the expected one;
- **command fidelity**: every check of the command's family passed (``command_fidelity_pass``);
- **text placed right**: the training caption nearest the command in the student's text-embedding
  space belongs to the command's family (``text_family_match``);
- **followed when placed right**: command fidelity over the episodes whose text was placed right --
  text robustness: a paraphrase the encoder puts next to the right behaviour must produce it.

Mean [95 % bootstrap CI] over episodes, in percent; ``n/a`` where a result folder predates a metric.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from lwbc.eval.stats import bootstrap_mean_ci
from lwbc.eval.suite import GENERALIZATION_CATEGORIES

COLUMNS: tuple[str, ...] = ("policy", "category", "episodes", "motion quality", "retrieval", "command fidelity",
                            "text placed right", "followed when placed right")
NOTE = ("Motion quality: the paper's kernel against the expected clip (pelvis-relative); retrieval: the nearest "
        "library clip by motion descriptor is the expected one; command fidelity: every check of the command's "
        "family passed (lwbc/eval/fidelity.py); text placed right: the nearest training caption in the student's "
        "text-embedding space is of the command's family; followed when placed right: command fidelity over those "
        "episodes. Mean [95 % bootstrap CI] over episodes.")


def percent_ci(values: pd.Series | np.ndarray) -> str:
    """``mean [low, high]`` in percent, ``n/a`` without finite values."""
    v = np.asarray(values, np.float64)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return "n/a"
    agg = bootstrap_mean_ci(v)
    return f"{100 * agg.mean:.1f} % [{100 * agg.ci_low:.1f}, {100 * agg.ci_high:.1f}]"


def unseen_behaviour_table(rows: pd.DataFrame) -> pd.DataFrame | None:
    """Per policy and category the rates of the module docstring (None without generalisation rows)."""
    if "experiment" not in rows:
        return None
    gen = rows[rows["experiment"] == "generalization"]
    if gen.empty:
        return None
    keys = ["policy", "category", "episode", "metric"]
    wide = gen.drop_duplicates(keys).set_index(keys)["value"].astype(float).unstack("metric")
    table = []
    for (policy, category), group in wide.groupby(level=["policy", "category"], sort=False):
        col = {m: group[m] if m in group else pd.Series(dtype=float) for m in
               ("motion_quality", "retrieval_accuracy", "command_fidelity_pass", "text_family_match")}
        placed = col["text_family_match"] == 1.0
        followed = col["command_fidelity_pass"][placed.reindex(col["command_fidelity_pass"].index, fill_value=False)]
        table.append({"policy": policy, "category": category, "episodes": len(group),
                      "motion quality": percent_ci(col["motion_quality"]),
                      "retrieval": percent_ci(col["retrieval_accuracy"]),
                      "command fidelity": percent_ci(col["command_fidelity_pass"]),
                      "text placed right": percent_ci(col["text_family_match"]),
                      "followed when placed right": percent_ci(followed)})
    order = {c: i for i, c in enumerate(GENERALIZATION_CATEGORIES)}
    frame = pd.DataFrame(table, columns=list(COLUMNS))
    policies = {p: i for i, p in enumerate(dict.fromkeys(frame["policy"]))}
    frame["_p"], frame["_c"] = frame["policy"].map(policies), frame["category"].map(order).fillna(len(order))
    return frame.sort_values(["_p", "_c"], kind="stable").drop(columns=["_p", "_c"]).reset_index(drop=True)


__all__ = ["COLUMNS", "NOTE", "percent_ci", "unseen_behaviour_table"]
