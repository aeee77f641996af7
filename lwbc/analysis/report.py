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
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from lwbc.errors import LwbcError
from lwbc.eval.stats import bootstrap_mean_ci

BASE_COLUMNS: tuple[str, ...] = ("policy", "episode", "item", "clip", "difficulty", "seed", "command", "steps",
                                 "terminated", "metric", "value")
EXTRA_COLUMNS: tuple[str, ...] = ("experiment", "category")
"""Columns added for the paper's experiments; files written before them are read as ``tracking``."""
FAILURE_COLUMNS: tuple[str, ...] = ("failure_reason", "failure_time_s")
"""Columns added with failure reasons; older files read a failed episode's reason as ``unknown``."""
GENERALIZATION_CATEGORIES: tuple[str, ...] = ("similar", "moderate", "different")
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


@dataclass(frozen=True)
class ResultFolder:
    """A result folder as read from disk."""

    path: Path
    summary: dict[str, Any]
    rows: pd.DataFrame
    """``metrics.csv`` with ``experiment`` and ``category`` always present."""

    @property
    def suite_name(self) -> str:
        """Name of the suite that produced the folder."""
        return str(self.summary.get("suite", {}).get("name", "?"))

    @property
    def policies(self) -> list[dict[str, Any]]:
        """The ``summary.json`` policy records (name, kind, source, sha256, text_encoder)."""
        return list(self.summary.get("policies", []))

    def artifact(self, policy: str, name: str) -> Path | None:
        """``artifacts/<policy slug>/<name>`` when the file exists, else None."""
        from lwbc.eval.runner import file_stem

        path = self.path / "artifacts" / file_stem(policy) / name
        return path if path.is_file() else None

    def artifacts(self, name: str) -> list[tuple[str, Path]]:
        """(policy, path) of every policy that has ``artifacts/<policy>/<name>``."""
        found = [(p["name"], self.artifact(p["name"], name)) for p in self.policies]
        return [(policy, path) for policy, path in found if path is not None]


def read_metrics_csv(path: Path) -> pd.DataFrame:
    """``metrics.csv`` as a frame; old files without ``experiment``/``category`` read as tracking."""
    try:
        rows = pd.read_csv(path, keep_default_na=False, dtype={"command": str, "item": str, "clip": str,
                                                               "experiment": str, "category": str,
                                                               "difficulty": str, "episode": str,
                                                               "failure_reason": str})
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError, OSError) as err:
        raise LwbcError(f"{path}: cannot read the metrics file ({err})") from err
    from lwbc.eval.results import normalise_rows

    columns = tuple(rows.columns)
    if columns not in (BASE_COLUMNS, BASE_COLUMNS + EXTRA_COLUMNS, BASE_COLUMNS + FAILURE_COLUMNS + EXTRA_COLUMNS):
        raise LwbcError(f"{path}: not a metrics file of lwbc eval: columns {list(columns)}, expected "
                        f"{list(BASE_COLUMNS)} optionally followed by {list(FAILURE_COLUMNS)} and "
                        f"{list(EXTRA_COLUMNS)}")
    rows = normalise_rows(rows, path)
    rows["experiment"] = rows["experiment"].replace("", "tracking")
    rows["value"] = pd.to_numeric(rows["value"], errors="coerce")
    rows["seed"] = pd.to_numeric(rows["seed"], errors="coerce").fillna(-1).astype(int)
    rows["terminated"] = rows["terminated"].astype(str).str.lower().isin(("true", "1"))
    return rows


def read_result(result_dir: str | Path) -> ResultFolder:
    """Read and check a result folder (``summary.json`` + ``metrics.csv``)."""
    path = Path(result_dir)
    summary_path, csv_path = path / "summary.json", path / "metrics.csv"
    if not path.is_dir() or not (summary_path.exists() or csv_path.exists() or (path / "run.json").exists()):
        raise LwbcError(f"{path}: not a result folder of lwbc eval (no summary.json, metrics.csv or run.json); "
                        "make one with: lwbc eval SUITE --policy CKPT --out DIR")
    if not summary_path.is_file():
        raise LwbcError(f"{summary_path}: missing; the evaluation did not finish (rerun the same lwbc eval "
                        "command with --resume to finish it and write summary.json)")
    if not csv_path.is_file():
        raise LwbcError(f"{csv_path}: missing; a result folder holds metrics.csv next to summary.json")
    try:
        summary = json.loads(summary_path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise LwbcError(f"{summary_path}: not valid JSON ({err})") from err
    if not isinstance(summary, dict) or "suite" not in summary or "policies" not in summary:
        raise LwbcError(f"{summary_path}: not a summary of lwbc eval (needs the keys 'suite' and 'policies')")
    return ResultFolder(path, summary, read_metrics_csv(csv_path))


def format_ci(mean: float, low: float, high: float, percent: bool = False, digits: int = 3) -> str:
    """``mean [low, high]`` (percent: values x 100 with one decimal and a % sign); "n/a" for NaN or None.

    None is how ``summary.json`` stores an aggregate without values (e.g. a paired difference of a
    metric no episode defined)."""
    if mean is None or not np.isfinite(mean):
        return "n/a"
    if low is None or high is None:
        low = high = float("nan")
    if percent:
        return f"{100 * mean:.1f} % [{100 * low:.1f}, {100 * high:.1f}]"
    return f"{mean:.{digits}g} [{low:.{digits}g}, {high:.{digits}g}]"


def aggregate(values: pd.Series | np.ndarray, percent: bool = False) -> str:
    """Bootstrap mean [95 % CI] of some episodes' values as table text."""
    agg = bootstrap_mean_ci(np.asarray(values, np.float64))
    return format_ci(agg.mean, agg.ci_low, agg.ci_high, percent)


def markdown_table(frame: pd.DataFrame) -> str:
    """A GitHub markdown table of ``frame`` (index dropped; cells as text, '|' escaped)."""
    def cell(value: object) -> str:
        return str(value).replace("|", "\\|").replace("\n", " ")

    head = "| " + " | ".join(cell(c) for c in frame.columns) + " |"
    rule = "|" + "|".join("---" for _ in frame.columns) + "|"
    body = ["| " + " | ".join(cell(v) for v in row) + " |" for row in frame.itertuples(index=False)]
    return "\n".join([head, rule, *body])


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
        date = dt.datetime.fromtimestamp(stamp, dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC") + " (file time)"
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


def _ci_frame(rows: pd.DataFrame, metric: str, group_col: str) -> pd.DataFrame:
    """policy x group bootstrap aggregates of one metric, for the bar figures."""
    out = []
    for (policy, group), g in rows[rows["metric"] == metric].groupby(["policy", group_col], sort=False):
        agg = bootstrap_mean_ci(g["value"].to_numpy())
        out.append({"policy": policy, group_col: group, "mean": agg.mean, "ci_low": agg.ci_low,
                    "ci_high": agg.ci_high})
    return pd.DataFrame(out, columns=["policy", group_col, "mean", "ci_low", "ci_high"])


def paper_tables_section(result: ResultFolder) -> list[str]:
    """The paper's unseen-commands and ablation tables, ours side by side with the paper's numbers."""
    from lwbc.analysis.plots import plot_metric_bars

    lines = ["## Motion quality on unseen commands", ""]
    table = unseen_commands_table(result)
    if table is None:
        lines += ["_Not in this result folder (no `generalization` experiment)._", ""]
    else:
        png = plot_metric_bars(_ci_frame(_experiment(result, "generalization"), "motion_quality", "category"),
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


def latent_section(result: ResultFolder) -> list[str]:
    """Latent-structure numbers and the t-SNE figure per CVAE policy with ``latents.npz``."""
    from lwbc.analysis.plots import plot_tsne
    from lwbc.analysis.tsne import STANDING_S, embed_latents, latent_structure, read_latents, subsample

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
        fmt = (lambda v: "n/a" if v is None else f"{v:.3f}")
        lines += [f"### {name}", "", f"- points: {stats['points']} over {stats['commands']} commands, categories "
                  f"{', '.join(stats['categories'])}", f"- silhouette by category: {fmt(stats['silhouette'])}",
                  f"- standing-phase spread ratio (first {STANDING_S} s vs the rest; < 1: a shared standing region): {fmt(stats['standing_spread_ratio'])}", ""]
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
                          "fell": "yes, at %.2f s" % t[np.argmax(fallen[s])] if fallen[s].any() else "no"})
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


__all__ = ["BASE_COLUMNS", "EXTRA_COLUMNS", "FAILURE_COLUMNS", "GENERALIZATION_CATEGORIES", "PAPER_UNSEEN",
           "PAPER_ABLATION",
           "IMITATION_LOSS_KEYS", "ResultFolder", "read_metrics_csv", "read_result", "format_ci", "aggregate",
           "markdown_table", "imitation_loss", "header_section", "unseen_commands_table", "ablation_table",
           "paper_tables_section",
           "latent_section", "interpolation_section", "transitions_section", "comparisons_section",
           "build_report"]
