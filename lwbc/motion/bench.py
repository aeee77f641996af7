"""``lwbc bench retarget``: retargeting throughput and quality on a fixed set of clips.

The set is the built-in motion library plus, when ``$LWBC_CMU_DIR`` (default
``../shared/data/cmu``, relative to the repository root) holds a ``manifest.json``, the CMU clips
of that manifest; the summary says whether they were included and from where. Throughput is measured on one core:
MuJoCo runs single-threaded and the retargeter pins BLAS to one thread, so ``frames_per_s``
is output frames (at 50 fps) per second of retargeting wall time, loading excluded.
"""

from __future__ import annotations

import os
import platform
import time
from pathlib import Path

import numpy as np

from lwbc.errors import LwbcError
from lwbc.motion.build import RETARGET_ERRORS, Failure
from lwbc.motion.retarget import G1Retargeter
from lwbc.motion.retarget_problem import make_retarget_cfg
from lwbc.motion.skeleton import HumanMotion

CMU_RELATIVE = Path("..") / "shared" / "data" / "cmu"
"""The CMU clips, relative to the repository root (never part of the repository)."""
CMU_ENV = "LWBC_CMU_DIR"
"""Environment variable naming the CMU clip folder (overrides ``CMU_RELATIVE``)."""


def repo_root() -> Path:
    """The checkout holding the ``lwbc`` package."""
    return Path(__file__).resolve().parents[2]


def cmu_folder() -> Path | None:
    """The CMU folder (``$LWBC_CMU_DIR``, else the shared one) if it holds a manifest, else None."""
    folder = Path(os.environ[CMU_ENV]) if os.environ.get(CMU_ENV) else repo_root() / CMU_RELATIVE
    folder = folder.resolve()
    return folder if (folder / "manifest.json").is_file() else None


def benchmark_sources(include_cmu: bool = True) -> tuple[dict[str, list[HumanMotion]], list[Failure]]:
    """The motions of each benchmark source, and the files that failed to load."""
    sources: dict[str, list[HumanMotion]] = {}
    failures: list[Failure] = []
    try:
        from lwbc.motion.builtin import builtin_motions
    except ImportError as error:
        failures.append(Failure("builtin", "load", f"the built-in motion library is unavailable ({error})"))
    else:
        sources["builtin"] = list(builtin_motions())
    folder = cmu_folder() if include_cmu else None
    if folder is not None:
        from lwbc.motion.bvh import load_bvh_folder

        result = load_bvh_folder(folder, folder / "manifest.json")
        sources["cmu"] = list(result.motions)
        failures += [Failure(str(f), "load", msg) for f, msg in result.failures]
    return sources, failures


def _aggregate(rows: list[dict]) -> dict:
    """Frame-weighted errors, totals and throughput of a list of per-clip rows."""
    if not rows:
        return {"num_clips": 0, "num_frames": 0}
    frames = np.array([r["num_frames"] for r in rows], dtype=np.float64)
    stance = np.array([r["stance_pairs"] for r in rows], dtype=np.float64)
    slide = np.array([r["mean_foot_slide_m_per_s"] for r in rows])
    seconds = sum(r["retarget_s"] for r in rows)
    return {
        "num_clips": len(rows), "num_frames": int(frames.sum()),
        "frames_per_s": float(frames.sum() / seconds),
        "mean_keypoint_err_m": float(np.sum(frames * [r["mean_keypoint_err_m"] for r in rows]) / frames.sum()),
        "max_keypoint_err_m": float(max(r["max_keypoint_err_m"] for r in rows)),
        "joint_limit_violations": int(sum(r["joint_limit_violations"] for r in rows)),
        "mean_foot_slide_m_per_s": float(np.sum(stance * slide) / stance.sum()) if stance.sum() else 0.0,
        "max_penetration_m": float(max(r["max_penetration_m"] for r in rows)),
        "retarget_s": float(seconds),
    }


def bench_retarget(include_cmu: bool = True, num_dof: int = 27) -> dict:
    """Retarget the benchmark set and return the summary (see module notes)."""
    sources, failures = benchmark_sources(include_cmu)
    retargeter = G1Retargeter(make_retarget_cfg(num_dof))
    rows: list[dict] = []
    for source, motions in sources.items():
        for motion in motions:
            start = time.perf_counter()
            try:
                stats = retargeter.retarget(motion).stats
            except RETARGET_ERRORS as error:
                failures.append(Failure(motion.name, "retarget", str(error)))
                continue
            seconds = time.perf_counter() - start
            rows.append({
                "name": motion.name, "source": source, "num_frames": stats["num_frames"],
                "retarget_s": seconds, "frames_per_s": stats["num_frames"] / seconds,
                "iterations": stats["iterations"],
                "stance_pairs": int(round(stats["stance_fraction"] * 2 * (stats["num_frames"] - 1))),
                **{k: stats[k] for k in ("mean_keypoint_err_m", "max_keypoint_err_m", "joint_limit_violations",
                                         "mean_foot_slide_m_per_s", "max_penetration_m")},
            })
    if not rows:
        raise LwbcError("no benchmark clip could be retargeted")
    return {
        **_aggregate(rows),
        "threads": 1, "num_dof": num_dof, "cpu": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(), "load_avg_1min": os.getloadavg()[0] if hasattr(os, "getloadavg") else None,
        "sources": {s: _aggregate([r for r in rows if r["source"] == s]) for s in sources},
        "cmu_included": "cmu" in sources, "cmu_dir": str(cmu_folder()) if "cmu" in sources else None,
        "clips": rows, "failures": [f.as_dict() for f in failures],
    }
