"""``lwbc motion check LIB``: the feasibility report of every clip of a library, as a table or JSON,
with optional per-clip plots.

``LIB`` is a motion library file or ``builtin`` (the built-in library, built in memory). The
report is recomputed from the clips with this version's thresholds, whatever the file's header
holds. The command exits 0 whether or not every clip is feasible; ``all_feasible`` in the JSON
(and the verdict column) says which.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from lwbc.errors import LwbcError
from lwbc.motion.check import CheckCfg, FeasibilityChecker, joint_speed_limit, thresholds
from lwbc.motion.library import MotionLibrary, load_motion_library

log = logging.getLogger(__name__)


def load_library_arg(lib: str) -> MotionLibrary:
    """The library named on the command line: a file, or ``builtin`` built in memory."""
    if lib == "builtin":
        from lwbc.motion.build import build_motion_library
        from lwbc.motion.builtin import builtin_motions

        log.info("retargeting the built-in library ...")
        library, failures = build_motion_library(builtin_motions(), check=False)
        if library is None or failures:
            raise LwbcError(f"the built-in library failed to build: {failures[0].clip}: {failures[0].error}"
                            if failures else "the built-in library is empty")
        return library
    if not Path(lib).exists():
        raise LwbcError(f"{lib}: no such motion library (give a file written by `lwbc motion build`, or 'builtin')")
    return load_motion_library(lib)


def summarise(reports: list[dict], cfg: CheckCfg) -> dict:
    """Library-wide figures: counts and the worst value of each thresholded quantity."""
    def worst(key: str, fn) -> float | None:
        values = [r[key] for r in reports if r[key] is not None]
        return float(fn(values)) if values else None
    agile = [r for r in reports if r["agile"]]
    calm = [r for r in reports if not r["agile"]]
    return {
        "num_clips": len(reports), "num_feasible": sum(r["feasible"] for r in reports),
        "all_feasible": all(r["feasible"] for r in reports),
        "infeasible": [r["clip"] for r in reports if not r["feasible"]],
        "worst_zmp_inside_share": worst("zmp_inside_share", min),
        "worst_zmp_margin_mm": worst("zmp_worst_margin_mm", min),
        "worst_joint_speed_rad_per_s": float(max(r["peak_joint_speed_rad_per_s"] for r in calm)) if calm else None,
        "worst_agile_joint_speed_rad_per_s": float(max(r["peak_joint_speed_rad_per_s"] for r in agile))
        if agile else None,
        "limit_violations": int(sum(r["limit_violations"] for r in reports)),
        "worst_float_mm": worst("stance_float_max_mm", max),
        "worst_slide_m_per_s": worst("stance_slide_max_m_per_s", max),
        "worst_keypoint_speed_m_per_s": worst("peak_keypoint_speed_m_per_s", max),
        "thresholds": thresholds(cfg),
    }


def report_table(reports: list[dict], cfg: CheckCfg) -> str:
    """One row per clip with the measured figures and the verdict."""
    import pandas as pd

    rows = [{
        "clip": r["clip"], "flight_%": round(100 * r["flight_share"], 1),
        "zmp_in_%": round(100 * r["zmp_inside_share"], 1),
        "zmp_margin_mm": None if r["zmp_worst_margin_mm"] is None else round(r["zmp_worst_margin_mm"], 1),
        "joint_speed": f"{r['peak_joint_speed_rad_per_s']:.1f}/{joint_speed_limit(r, cfg):g}",
        "near_limit_%": round(100 * r["near_limit_share"], 1), "violations": r["limit_violations"],
        "float_mm": round(r["stance_float_max_mm"], 1), "slide_m_per_s": round(r["stance_slide_max_m_per_s"], 3),
        "keypoint_speed_m_per_s": round(r["peak_keypoint_speed_m_per_s"], 2),
        "verdict": "feasible" if r["feasible"] else "INFEASIBLE"} for r in reports]
    return pd.DataFrame(rows).to_string(index=False)


def threshold_line(cfg: CheckCfg) -> str:
    """The verdict's rule in words."""
    return (f"feasible: ZMP inside the support polygon in >= {100 * cfg.min_zmp_inside_share:g} % of non-flight "
            f"frames, peak joint speed <= {cfg.max_joint_speed_rad_per_s:g} rad/s "
            f"({cfg.max_joint_speed_agile_rad_per_s:g} for kicks and jumps), {cfg.max_limit_violations} joint-limit "
            f"violations, planted-foot float "
            f"<= {cfg.max_float_mm:g} mm")


def plot_clip(checker: FeasibilityChecker, clip, out: Path) -> Path:
    """Save a three-panel figure of one clip: ZMP margin, joint speed, lowest sole heights."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cfg, s = checker.cfg, checker.series(clip)
    t = s["t_s"]
    fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    axes[0].plot(t, 1000 * s["zmp_margin_m"], lw=1)
    axes[0].axhline(0.0, color="k", lw=0.8)
    axes[0].fill_between(t, 0, 1, where=np.isnan(s["zmp_margin_m"]), color="0.85",
                         transform=axes[0].get_xaxis_transform(), label="flight")
    axes[0].set_ylabel("ZMP margin (mm)")
    axes[0].legend(loc="upper right")
    limit = cfg.max_joint_speed_agile_rad_per_s if clip.check.get("agile") else cfg.max_joint_speed_rad_per_s
    axes[1].plot(t, s["joint_speed_rad_per_s"], lw=1)
    axes[1].axhline(limit, color="r", lw=0.8)
    axes[1].set_ylabel("peak joint speed (rad/s)")
    for side, name in enumerate(("left", "right")):
        axes[2].plot(t, 1000 * s["sole_low_z_m"][:, side], lw=1, label=f"{name} foot")
    axes[2].axhline(cfg.max_float_mm, color="r", lw=0.8)
    axes[2].set_ylim(-2, 60)
    axes[2].set_ylabel("lowest sole (mm)")
    axes[2].set_xlabel("time (s)")
    axes[2].legend(loc="upper right")
    fig.suptitle(clip.name)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=80)
    plt.close(fig)
    return out


def check_library(lib: str, plot_dir: str | None = None) -> tuple[dict, CheckCfg]:
    """The feasibility report of every clip of ``lib`` (plots into ``plot_dir`` when given) and the
    thresholds it was judged by."""
    import dataclasses

    library = load_library_arg(lib)
    checker = FeasibilityChecker(library.num_dof)
    reports = [checker.check_clip(c) for c in library.clips]
    plots = []
    if plot_dir is not None:
        for clip, report in zip(library.clips, reports):
            target = Path(plot_dir) / f"{clip.name}.png"
            plots.append(str(plot_clip(checker, dataclasses.replace(clip, check=report), target)))
    return {"library": lib, **summarise(reports, checker.cfg), "plots": plots, "clips": reports}, checker.cfg


def check_report_text(summary: dict, cfg: CheckCfg) -> str:
    """The human-readable report: the table, the count of feasible clips, each failing clip's reasons."""
    reports = summary["clips"]
    lines = [report_table(reports, cfg),
             f"{summary['num_feasible']} of {summary['num_clips']} clips feasible. {threshold_line(cfg)}"]
    lines += [f"{r['clip']}: " + "; ".join(r["failed"]) for r in reports if not r["feasible"]]
    return "\n".join(lines)
