"""``report.md`` for a result folder of ``lwbc eval``, rebuilt from its saved files only.

The report reads ``summary.json`` (suite, date, policies), ``metrics.csv`` (one row per episode
and metric) and ``artifacts/<policy>/*.npz``; it never reruns a simulation, so rebuilding it is
cheap and gives the same text for the same files. Every aggregate is the episode-level
bootstrap mean and 95 % interval of :func:`lwbc.eval.stats.bootstrap_mean_ci`, the function
``lwbc eval`` uses for ``summary.json``. Experiments missing from the folder are left out with a
note, so a smoke or tracking run gets a short report and a paper run the full one.
"""

from __future__ import annotations

import datetime as dt
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from lwbc.analysis.tables import aggregate, ci_frame, format_ci, markdown_table
from lwbc.errors import LwbcError
from lwbc.eval.results import ResultFolder, read_result
from lwbc.eval.suite import GENERALIZATION_CATEGORIES

PAPER_UNSEEN: dict[str, tuple[float, float, float]] = {"CLIP+CVAE": (80.92, 69.58, 54.62),
                                                       "CLIP+MLP": (80.62, 64.20, 50.28)}
"""The paper's "Motion Quality Metric on unseen commands" (%, similar / moderate / different)."""
PAPER_ABLATION: dict[str, tuple[str, str, str]] = {"CVAE": ("96.2 %", "99.10 %", "0.085"),
                                                   "No-Symm": ("91.6 %", "98.50 %", "0.107"),
                                                   "No-Rel": ("93.8 %", "96.60 %", "0.098"),
                                                   "MLP": ("91.9 %", "96.81 %", "0.091")}
"""The paper's ablation table (motion quality, stability, imitation loss)."""
IMITATION_LOSS_KEYS: tuple[str, ...] = ("final_imitation_loss", "imitation_loss")
"""``train_config`` keys (first found wins) holding a student's final imitation loss."""


def imitation_loss(record: dict[str, Any]) -> str:
    """A student's final imitation loss from its checkpoint's ``train_config``, or why it is "n/a"."""
    from lwbc.eval.provenance import file_sha256
    from lwbc.policies.checkpoint import read_checkpoint

    source = Path(str(record.get("source", "")))
    if record.get("kind") not in ("cvae", "mlp") or not source.is_file():
        return "n/a"
    try:
        if record.get("sha256") and file_sha256(source) != record["sha256"]:
            return "n/a (checkpoint changed since the run)"
        meta, _ = read_checkpoint(source)
    except LwbcError:
        return "n/a"
    config = meta.get("train_config") or {}
    for key in IMITATION_LOSS_KEYS:
        if isinstance(config.get(key), (int, float)):
            return f"{float(config[key]):.3f}"
    return "n/a"


def _experiment(result: ResultFolder, name: str) -> pd.DataFrame:
    return result.rows[result.rows["experiment"] == name]


def display_source(source: str | None) -> str:
    """A checkpoint path as a report shows it: shipped checkpoints by their place in the package."""
    from lwbc.policies.checkpoint import SHIPPED_DIR

    if not source:
        return "n/a"
    path = Path(source)
    try:
        return f"shipped `{path.stem}` (lwbc/assets/checkpoints/{path.resolve().relative_to(SHIPPED_DIR).as_posix()})"
    except ValueError:
        return str(source)


def display_suite(path: str | None) -> str:
    """A suite path as a report shows it: shipped suites by name."""
    from lwbc.eval.suite import SHIPPED_SUITES_DIR

    if not path:
        return "(built in)"
    try:
        relative = Path(path).resolve().relative_to(SHIPPED_SUITES_DIR)
    except ValueError:
        return f"`{path}`"
    return f"shipped `{relative.with_suffix('').as_posix()}` (lwbc/suites/{relative.as_posix()})"


def header_section(result: ResultFolder) -> list[str]:
    """Title, suite, date and the policies with checkpoint hash and text encoder."""
    suite = result.summary.get("suite", {})
    date = result.summary.get("created") or result.summary.get("date")
    if not date:
        stamp = (result.path / "summary.json").stat().st_mtime
        date = dt.datetime.fromtimestamp(stamp, dt.UTC).strftime("%Y-%m-%d %H:%M UTC") + " (file time)"
    lines = [f"# Evaluation report: suite `{result.suite_name}`", "",
             f"- suite file: {display_suite(suite.get('path'))} (sha256 `{str(suite.get('sha256', ''))[:16]}`)",
             f"- date: {date}", f"- motions: `{result.summary.get('motions', '?')}`",
             f"- episodes per policy: {result.summary.get('episodes_per_policy', '?')}", "", "## Policies", ""]
    table = []
    for p in result.policies:
        encoder = p.get("text_encoder") or "none (no text input)"
        if p.get("text_encoder") and not str(p["text_encoder"]).startswith("clip"):
            encoder += " (the paper used CLIP)"
        table.append({"policy": p.get("name"), "kind": p.get("kind"), "checkpoint": display_source(p.get("source")),
                      "sha256": p.get("sha256") or "n/a", "text encoder": encoder})
    lines.append(markdown_table(pd.DataFrame(table, columns=["policy", "kind", "checkpoint", "sha256",
                                                             "text encoder"])))
    return lines + [""]


def unseen_commands_table(result: ResultFolder) -> pd.DataFrame | None:
    """Motion quality per generalisation category, ours (mean [CI]) above the paper's rows."""
    rows = _experiment(result, "generalization")
    rows = rows[rows["metric"] == "motion_quality"]
    if rows.empty:
        return None
    table = []
    for p in result.policies:
        mine = rows[rows["policy"] == p["name"]]
        if mine.empty:
            continue
        cells = {c: aggregate(mine.loc[mine["category"] == c, "value"], percent=True)
                 for c in GENERALIZATION_CATEGORIES}
        table.append({"model": f"{p['name']} ({p.get('text_encoder') or '?'} + {p.get('kind')}, ours)", **cells})
    for model, values in PAPER_UNSEEN.items():
        table.append({"model": f"{model} (paper)", **{c: f"{v:.2f} %" for c, v in zip(GENERALIZATION_CATEGORIES,
                                                                                      values)}})
    return pd.DataFrame(table, columns=["model", *GENERALIZATION_CATEGORIES])


def ablation_table(result: ResultFolder) -> tuple[pd.DataFrame, list[str]]:
    """Motion quality, stability and imitation loss per policy next to the paper's ablation columns."""
    notes = []
    tracking = _experiment(result, "tracking")
    stability = _experiment(result, "stability")
    if stability[stability["metric"] == "stability"].empty:
        stability = result.rows
        notes.append("no `stability` experiment in this folder: Stability is the `stability` metric of "
                     "whichever episodes computed it (n/a when none did)")
    else:
        notes.append("Stability: success over 1000 control steps in the `stability` experiment")
    notes.append("Motion Quality: the paper's motion quality (its definition, not the README's success rule) over "
                 "the `tracking` experiment's episodes; Imitation Loss: the checkpoint's "
                 f"`train_config` ({' or '.join(IMITATION_LOSS_KEYS)})")
    columns: dict[str, list[str]] = {"metric": ["Motion Quality (paper)", "Stability", "Imitation Loss"]}
    for p in result.policies:
        name = p["name"]
        quality = tracking[(tracking["policy"] == name) & (tracking["metric"] == "motion_quality")]["value"]
        stable = stability[(stability["policy"] == name) & (stability["metric"] == "stability")]["value"]
        columns[f"{name} (ours)"] = [aggregate(quality, percent=True), aggregate(stable, percent=True),
                                     imitation_loss(p)]
    for model, values in PAPER_ABLATION.items():
        columns[f"{model} (paper)"] = list(values)
    return pd.DataFrame(columns), notes


def paper_tables_section(result: ResultFolder) -> list[str]:
    """The paper's unseen-commands and ablation tables, ours side by side with the paper's numbers."""
    from lwbc.analysis.plots import plot_metric_bars

    lines = ["## Motion quality on unseen commands", ""]
    table = unseen_commands_table(result)
    if table is None:
        lines += ["_Not in this result folder (no `generalization` experiment)._", ""]
    else:
        png = plot_metric_bars(ci_frame(_experiment(result, "generalization"), "motion_quality", "category"),
                               "category", result.path / "unseen_commands.png", "Motion quality on unseen commands",
                               "motion quality (%)", scale=100.0)
        lines += [markdown_table(table), "", "Ours: mean [95 % bootstrap CI] over episodes.", "",
                  f"![unseen commands]({png.name})", ""]
        from lwbc.analysis.unseen import NOTE, unseen_behaviour_table

        behaviour = unseen_behaviour_table(result.rows)
        if behaviour is not None:
            lines += ["### What the robot did on unseen commands", "", markdown_table(behaviour), "", NOTE, ""]
    frame, notes = ablation_table(result)
    lines += ["## Ablation", "", markdown_table(frame), ""] + [f"- {n}" for n in notes] + [""]
    return lines


def _three_digits(value: float | None) -> str:
    return "n/a" if value is None else f"{value:.3f}"


def latent_section(result: ResultFolder) -> list[str]:
    """Latent-structure numbers and the t-SNE figure per CVAE policy with ``latents.npz``."""
    from lwbc.analysis.plots import plot_tsne
    from lwbc.analysis.tsne import STANDING_S, embed_latents, latent_structure, subsample
    from lwbc.eval.latent import read_latents

    lines = ["## Latent structure", ""]
    found = result.artifacts("latents.npz")
    if not found:
        return lines + ["_Not in this result folder (no `artifacts/<policy>/latents.npz`)._", ""]
    for name, path in found:
        latents = read_latents(path)
        stats = latent_structure(latents)
        keep = subsample(len(latents.mu))
        png = plot_tsne(embed_latents(latents.mu[keep]), latents.command_index[keep], latents.commands,
                        latents.categories, latents.mirror_of, result.path / f"tsne_{path.parent.name}.png",
                        title=f"t-SNE of {name}'s latent means")
        lines += [f"### {name}", "", f"- points: {stats['points']} over {stats['commands']} commands, categories "
                  f"{', '.join(stats['categories'])}", f"- silhouette by category (after the first {STANDING_S} s, as in the latent table): "
                  f"{_three_digits(stats['silhouette'])}",
                  f"- standing-phase spread ratio (first {STANDING_S} s vs the rest; < 1: a shared standing region): {_three_digits(stats['standing_spread_ratio'])}", ""]
        if stats["mirror_pairs"]:
            lines += [markdown_table(pd.DataFrame(stats["mirror_pairs"]).round(3)), ""]
        lines += [f"![t-SNE {name}]({png.name})", ""]
    return lines


def _direction_deg(xy: np.ndarray) -> tuple[float, float]:
    """Heading (deg, 0 = +x forward, 90 = +y left) and length (m) of a path's net displacement."""
    valid = xy[np.isfinite(xy).all(axis=1)]
    if len(valid) < 2:
        return float("nan"), float("nan")
    d = valid[-1] - valid[0]
    return float(np.degrees(np.arctan2(d[1], d[0]))), float(np.linalg.norm(d))


def _path_jerk(xy: np.ndarray, dt_s: float) -> float:
    """Mean norm of a ground path's third derivative (m/s^3): low for a smooth walk."""
    valid = xy[np.isfinite(xy).all(axis=1)]
    if len(valid) < 4 or dt_s <= 0:
        return float("nan")
    return float(np.mean(np.linalg.norm(np.diff(valid, n=3, axis=0), axis=1)) / dt_s**3)


def interpolation_section(result: ResultFolder) -> list[str]:
    """Travel direction, distance and path smoothness per alpha and method; falls; the CoM figure."""
    from lwbc.analysis.plots import plot_interpolation

    lines = ["## Interpolation", ""]
    items = result.artifacts("interpolation.npz")
    if not items:
        return lines + ["_Not in this result folder (no `artifacts/<policy>/interpolation.npz`)._", ""]
    rows = _experiment(result, "interpolation")
    for name, path in items:
        with np.load(path, allow_pickle=False) as data:
            alpha, methods, com = data["alpha"], [str(m) for m in data["method"]], data["com_xy"]
            time_s, a, b = data["time_s"], str(data["command_a"]), str(data["command_b"])
        dt_s = float(np.median(np.diff(time_s))) if len(time_s) > 1 else 0.0
        table = []
        for m, method in enumerate(methods):
            for k, value in enumerate(alpha):
                heading, dist = _direction_deg(com[m, k])
                table.append({"method": method, "alpha": f"{value:.2f}",
                              "heading_deg": "n/a" if np.isnan(heading) else f"{heading:.1f}",
                              "distance_m": "n/a" if np.isnan(dist) else f"{dist:.2f}",
                              "path_jerk_m_per_s3": f"{_path_jerk(com[m, k], dt_s):.3g}"})
        png = plot_interpolation(com, alpha, methods, result.path / f"interpolation_{path.parent.name}.png", a, b)
        lines += [f"### {name}", "", f"Blending A = {a!r} (alpha 0) into B = {b!r} (alpha 1). Heading: direction "
                  "of the net CoM displacement (0 deg forward, 90 deg left).", "", markdown_table(pd.DataFrame(table)),
                  ""]
        mine = rows[rows["policy"] == name].drop_duplicates("episode")
        if not mine.empty:
            falls = mine.groupby("category")["terminated"].agg(["sum", "count"])
            lines += ["Falls: " + ", ".join(f"{c or 'all'} {int(r['sum'])} of {int(r['count'])} episodes"
                                             for c, r in falls.iterrows()), ""]
        lines += [f"![interpolation {name}]({png.name})", ""]
    return lines


TRANSITION_WINDOW_S = 0.5
"""Half-width of the window around a command switch that counts as 'around the switch'."""


def transitions_section(result: ResultFolder) -> list[str]:
    """Peak jerk and action rate within +-0.5 s of each switch against the steady state; falls; timelines."""
    from lwbc.analysis.plots import plot_transitions

    lines = ["## Transitions", ""]
    items = result.artifacts("transitions.npz")
    if not items:
        return lines + ["_Not in this result folder (no `artifacts/<policy>/transitions.npz`)._", ""]
    for name, path in items:
        with np.load(path, allow_pickle=False) as data:
            t, idx, jerk, rate, fallen = (data[k] for k in ("time_s", "command_index", "jerk", "action_rate",
                                                            "fallen"))
            sequences = [str(s) for s in data["sequences"]]
        table = []
        for s, sequence in enumerate(sequences):
            switches = t[1:][np.diff(idx[s]) != 0]
            near = np.zeros(len(t), bool)
            for when in switches:
                near |= np.abs(t - when) <= TRANSITION_WINDOW_S
            alive = ~np.cumsum(fallen[s]).astype(bool)  # after a fall the signals are no longer a transition
            def peak(x: np.ndarray, mask: np.ndarray) -> str:
                x = x[mask & np.isfinite(x)]
                return f"{x.max():.3g}" if len(x) else "n/a"

            table.append({"sequence": sequence, "switches": len(switches),
                          "peak_jerk_switch_m_per_s3": peak(jerk[s], near & alive),
                          "peak_jerk_steady_m_per_s3": peak(jerk[s], ~near & alive),
                          "peak_action_rate_switch_rad_per_s": peak(rate[s], near & alive),
                          "peak_action_rate_steady_rad_per_s": peak(rate[s], ~near & alive),
                          "fell": f"yes, at {t[np.argmax(fallen[s])]:.2f} s" if fallen[s].any() else "no"})
        png = plot_transitions(t, idx, jerk, rate, fallen, sequences, result.path / f"transitions_{path.parent.name}.png")
        lines += [f"### {name}", "", f"Switch: within {TRANSITION_WINDOW_S} s of a command change; steady: the "
                  "rest (both before any fall).", "", markdown_table(pd.DataFrame(table)), "",
                  f"![transitions {name}]({png.name})", ""]
    return lines


def comparisons_section(result: ResultFolder) -> list[str]:
    """Paired differences (policy - baseline, same episodes and seeds) stored in ``summary.json``."""
    comparisons = result.summary.get("comparisons") or []
    if not comparisons:
        return []
    lines = ["## Paired comparison", "",
             "Differences over the same episodes and seeds (policy minus baseline), mean [95 % bootstrap CI]; "
             "an interval that excludes 0 is a difference this run resolves.", ""]
    for comp in comparisons:
        experiments = comp.get("by_experiment") or {"all": comp.get("difference", {})}
        table = []
        for experiment, metrics in experiments.items():
            for metric, d in metrics.items():
                table.append({"experiment": experiment, "metric": metric, "episodes": d.get("n"),
                              f"{comp['policy']} - {comp['baseline']}": format_ci(d["mean"], d["ci_low"],
                                                                                  d["ci_high"])})
        lines += [f"### {comp['policy']} vs {comp['baseline']}", "", markdown_table(pd.DataFrame(table)), ""]
    return lines


def fidelity_section(result: ResultFolder) -> list[str]:
    """Command fidelity of the text-only experiments (table from :mod:`lwbc.eval.command_fidelity`)."""
    from lwbc.eval.command_fidelity import command_fidelity_section

    return command_fidelity_section(result.rows, markdown_table)


def build_report(result_dir: str | Path) -> Path:
    """Write ``report.md`` and its PNG figures into the result folder; return the report's path."""
    from lwbc.analysis.tracking_tables import tracking_section

    result = read_result(result_dir)
    lines = header_section(result)
    for section in (paper_tables_section, fidelity_section, comparisons_section, tracking_section, latent_section,
                    interpolation_section, transitions_section):
        lines += section(result)
    out = result.path / "report.md"
    out.write_text("\n".join(lines).rstrip() + "\n", encoding="utf-8")
    return out


__all__ = ["PAPER_UNSEEN", "PAPER_ABLATION", "IMITATION_LOSS_KEYS", "imitation_loss", "header_section",
           "unseen_commands_table", "ablation_table", "paper_tables_section", "latent_section",
           "interpolation_section", "transitions_section", "comparisons_section", "build_report"]
