"""``lwbc training-report teacher|students``: the markdown pages of ``reports/teacher/`` and
``reports/students/``, written from a run folder's training state and an ``lwbc eval tracking``
result folder (nothing is re-run)."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path
from typing import Any

from lwbc.analysis.training_report import (
    comparison_table, compute_time_s, per_clip_success, plot_learning_curve, plot_student_curves, read_run,
    read_summary, tracking_table, window_means,
)
from lwbc.analysis.progress import cpu_hours
from lwbc.errors import LwbcError
from lwbc.train.student_run import STUDENT_CLIP_START_SHARE

PAPER_PUSH_INTERVAL_S = (10.0, 15.0)
"""The paper's push interval as a training configuration records it (``lwbc.sim.randomization``'s
default; reports read saved files and do not import the simulator)."""

PPO_KEYS = ("learning_rate", "num_learning_epochs", "num_mini_batches", "entropy_coef", "lambda_sym",
            "init_noise_std", "num_steps_per_env")
TEACHER_TARGETS = ("under the success rule, easy clips >= 95 %, hard clips >= 80 %, the 13 CMU clips >= 80 %; "
                   "paper motion quality >= 0.90")


def motions_option(motions_id: str) -> str:
    """The ``--motions`` option that rebuilds a library from its id (``builtin@2,bvh:cmu@capture2``
    -> `` --motions builtin,bvh:…/cmu``); empty for the default built-in library."""
    parts = [part.split("@", 1)[0] for part in motions_id.split(",") if part]
    if not parts or parts == ["builtin"]:
        return ""
    return " --motions " + ",".join(f"bvh:…/{p[4:]}" if p.startswith("bvh:") else p for p in parts)

def _stages(run: dict[str, Any]) -> list[dict[str, Any]]:
    """Consecutive training stages (a warm start begins a new one) with their settings and cost."""
    bounds = [0] + [int(p["iteration"]) for p in run["parents"]] + [run["iteration"]]
    configs = [p["config"] for p in run["parents"]] + [run["config"]]
    stages = []
    for (lo, hi), config in zip(zip(bounds[:-1], bounds[1:]), configs):
        rows = [h for h in run["history"] if lo < h["iteration"] <= hi]
        steps = (hi - lo) * config["num_steps_per_env"] * config["task"]["num_envs"]
        stages.append({"iterations": (lo, hi), "env_steps": steps, "compute_h": compute_time_s(rows) / 3600,
                       "settings": {k: config.get(k) for k in PPO_KEYS}})
    return stages


def write_teacher_report(run_dir: str | Path, eval_dir: str | Path, out_dir: str | Path,
                         policy: str | None = None, shipped: str | None = None) -> Path:
    """``reports/teacher/README.md`` with the learning curve, configuration and tracking tables
    (``policy``: the evaluated policy's name, by default the first that is not a ``test:`` one)."""
    run, summary = read_run(run_dir), read_summary(eval_dir)
    if policy is None:
        candidates = [p for p in summary["aggregates"] if not p.startswith("test:")]
        if not candidates:
            raise LwbcError(f"{eval_dir}: the evaluation holds only test policies")
        policy = candidates[0]
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    stages = _stages(run)
    plot_learning_curve(run["history"], out / "learning_curve.png",
                        marks=tuple(s["iterations"][0] for s in stages[1:]))
    (out / "config.json").write_text(json.dumps({"config": run["config"], "warm_started_from": run["parents"]},
                                                indent=2) + "\n")
    total_steps = sum(s["env_steps"] for s in stages)
    total_h = sum(s["compute_h"] for s in stages)
    config = run["config"]
    motions = (run.get("motions") or config.get("motions") or "").strip()
    lines = [f"# Teacher: PPO motion tracking ({config['task'].get('preset', 'paper')} preset"
             + (f", motions `{motions}`)" if motions else ")"), ""]
    if shipped:
        lines += [f"Shipped as `{shipped}` (`--policy teacher` anywhere a checkpoint is asked for).", ""]
    lines += [f"- training: {run['iteration']} PPO iterations, {total_steps:,} environment steps, "
              f"{total_h:.2f} h on 2 CPU cores (sum of the iterations' collect and update times), "
              f"{config['task']['num_envs']} worlds, seed {config['task']['seed']}, the paper's randomisation "
              "and pushes on",
              f"- run folder: `{Path(run_dir).as_posix()}` (newest training state; `--resume` continues it exactly)",
              "- configuration: [config.json](config.json); learning curve: [learning_curve.png](learning_curve.png)",
              "", "Stages (a dashed line in the curve marks where the PPO settings changed, started with "
              "`lwbc train teacher --init-from PREVIOUS_RUN ...`):", "",
              "| iterations | env steps | compute (h) | " + " | ".join(PPO_KEYS) + " |",
              "|---" * (3 + len(PPO_KEYS)) + "|"]
    for s in stages:
        lo, hi = s["iterations"]
        lines.append(f"| {lo}-{hi} | {s['env_steps']:,} | {s['compute_h']:.2f} | "
                     + " | ".join(str(s["settings"][k]) for k in PPO_KEYS) + " |")
    lines += ["", "![learning curve](learning_curve.png)", "",
              "Per-iteration means, first 50 iterations -> last 50 iterations:", "",
              "| quantity | first 50 | last 50 |", "|---|---|---|"]
    labels = {"Reward/keypoint_tracking": "keypoint tracking reward per step",
              "Reward/joint_tracking": "joint tracking reward per step",
              "Reward/body_pos": "body position tracking kernel per step",
              "Reward/anchor_pos": "anchor position tracking kernel per step",
              "Reward/termination": "terminations per world-step",
              "Episode/length_s": "finished-episode length (s)",
              "Loss/entropy": "policy entropy", "Curriculum/level": "curriculum level (share of hard clips)"}
    for key, first, last in window_means(run["history"], list(labels)):
        if math.isfinite(first) or math.isfinite(last):  # a preset without the term logs none
            lines.append(f"| {labels[key]} | {first:.4g} | {last:.4g} |")
    lines += _tracking_sections(summary, [policy], baseline="test:reference")
    lines += ["", f"Targets (issue): {TEACHER_TARGETS}."]
    extra = [(name, title) for name, title in (("shipped.md", "the shipped teacher against the targets, a "
                                                               "filmstrip and what still fails"),
                                               ("ab.md", "A/B of the teacher presets at equal CPU time"),
                                               ("progress.md", "the next teacher's run in progress"))
             if (out / name).is_file()]
    if extra:
        lines += ["", "See also: " + "; ".join(f"[{title}]({name})" for name, title in extra) + "."]
    copy_eval_summary(eval_dir, out)
    page = out / "README.md"
    page.write_text("\n".join(lines) + "\n")
    return page


def _tracking_intro(summary: dict) -> list[str]:
    suite = summary["suite"]["config"]
    pert = suite["perturbations"]
    conditions = ("the paper's randomisation" if pert["randomization"] and pert["randomization_scale"] == 1.0
                  else f"randomisation x{pert['randomization_scale']}" if pert["randomization"] else "no randomisation")
    conditions += " and pushes" if pert["pushes"] else ", no pushes"
    seeds = summary.get("seeds", {})
    lines = ["", "## Tracking evaluation", "",
             f"`lwbc eval {suite['name']}`: every clip from its first frame to its end under {conditions}, "
             f"{seeds.get('seeds', '?')} seeds per clip (base seed {seeds.get('base_seed', '?')}); mean [95 % "
             "bootstrap CI] over episodes. Success: the README's success rule (the clip completed with no "
             "fall, the mean keypoint error never above 0.5 m and the heading error never above 45 degrees). "
             "The evaluation's files are beside this page (summary.json, metrics.csv).", ""]
    return lines


def _tracking_sections(summary: dict, policies: list[str], baseline: str | None = None) -> list[str]:
    lines = _tracking_intro(summary)
    for policy in policies:
        lines += [f"**{policy}**", "", tracking_table(summary, policy)]
    if baseline and baseline in summary["aggregates"]:
        lines += ["Baseline in the same run: the reference joint angles played as PD targets, no policy "
                  f"(`{baseline}`):", "", tracking_table(summary, baseline)]
    shown = policies + ([baseline] if baseline and baseline in summary["aggregates"] else [])
    lines += ["Per clip:", "", per_clip_success(summary, shown)]
    return lines


def write_students_report(runs: dict[str, str | Path], eval_dir: str | Path, out_dir: str | Path,
                          teacher: str = "teacher") -> Path:
    """``reports/students/README.md``: DAgger curves of each student and teacher vs students tracking."""
    summary = read_summary(eval_dir)
    missing = [p for p in [teacher, *runs] if p not in summary["aggregates"]]
    if missing:
        raise LwbcError(f"{eval_dir}: the evaluation has no policy {', '.join(missing)}; "
                        f"it has {', '.join(summary['aggregates'])}")
    loaded = {name: _student_run(path) for name, path in runs.items()}
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    with_history = {name: run["history"] for name, run in loaded.items() if run["history"]}
    if len(with_history) == len(loaded):
        plot_student_curves(with_history, out / "loss_curves.png")
    (out / "config.json").write_text(json.dumps({name: run["config"] for name, run in loaded.items()}, indent=2)
                                     + "\n")
    lines = ["# Students: DAgger distillation of the teacher into text-conditioned CVAE and MLP policies", "",
             "| student | iterations | env steps | CPU-hours | preset | encoder | relative tracking | "
             "final imitation loss | final RMS action error (rad) |", "|---" * 9 + "|"]
    for name, run in loaded.items():
        cfg, hist = run["config"], run["history"]
        steps = run["iteration"] * cfg["steps_per_iteration"] * cfg["task"]["num_envs"]
        last = hist[-20:]
        if last:
            mse = f"{sum(h['action_mse'] for h in last) / len(last):.4f}"
            err = f"{sum(h['action_err_rad'] for h in last) / len(last):.4f}"
            hours = f"{cpu_hours(hist)[-1]:.2f}"
        else:  # from the checkpoint alone: its recorded final loss; the curve is not kept there
            mse, err, hours = f"{cfg.get('final_imitation_loss', float('nan')):.4f}", "n/a", "n/a"
        lines.append(f"| {name} | {run['iteration']} | {steps:,} | {hours} | "
                     f"{cfg['preset']} | {runs_encoder(run)} | {cfg['relative_tracking']} | {mse} | {err} |")
    lines += ["", "Each was trained with (the same budget for every student)", "", "```bash"]
    for name, run in loaded.items():
        cfg = run["config"]
        flags = " --no-relative-tracking" if not cfg["relative_tracking"] else ""
        flags += "" if cfg.get("text_normalization", False) else " --no-text-normalization"
        pushes = cfg.get("task", {}).get("randomization", {}).get("push_interval_s")
        if pushes is not None and [float(x) for x in pushes] == list(PAPER_PUSH_INTERVAL_S):
            flags += " --randomization paper"
        share = float(cfg.get("task", {}).get("clip_start_share", 0.0))
        if share != STUDENT_CLIP_START_SHARE:  # runs before the setting started every episode at a random phase
            flags += f" --clip-start-share {share:g}"
        motions = motions_option(run.get("motions", ""))
        lines.append(f"lwbc train student --teacher teacher --arch {cfg['arch']} --encoder "
                     f"{runs_encoder(run).split(':')[0]} --preset {cfg['preset']}{motions} --out runs/student-{name} "
                     f"--iterations {run['iteration']} --envs {cfg['task']['num_envs']}{flags}")
    lines += ["```", "", "Final values are means over the last 20 iterations. CPU-hours: CPU time of the training "
              "process, all its threads (runs that predate this record count their wall-clock collect + learn time). "
              "Configuration: [config.json](config.json).", ""]
    if any("bvh:" in str(run.get("motions", "")) for run in loaded.values()):
        lines += ["(`bvh:…/NAME`: the folder of BVH clips with their manifest that the run was trained on; the "
                  "library id the run records is in config.json.)", ""]
    if len(with_history) < len(loaded):
        lines += ["(Built from the student checkpoints: their training states, which hold the per-iteration "
                  "curves, are not kept; the final imitation loss is the one each checkpoint records.)", ""]
    if (out / "loss_curves.png").is_file():
        lines += ["![DAgger curves](loss_curves.png)", ""]
    policies = [teacher, *runs]
    lines += _tracking_intro(summary)
    lines += ["## Teacher vs students", ""]
    for group in ("overall", "easy", "hard"):
        lines += [f"{group} clips:", "", comparison_table(summary, policies, group)]
    lines += ["Per clip:", "", per_clip_success(summary, policies)]
    copy_eval_summary(eval_dir, out)
    page = out / "README.md"
    page.write_text("\n".join(lines) + "\n")
    return page


def _student_run(path: str | Path) -> dict[str, Any]:
    """A student run folder's newest state, or (when only the policy is kept) its checkpoint:
    a ``.pt`` file or a shipped name, read as a run without history."""
    source = Path(path)
    if source.is_dir():
        return read_run(source)
    from lwbc.policies.checkpoint import read_checkpoint

    meta, _ = read_checkpoint(str(path))
    if meta["kind"] not in ("cvae", "mlp"):
        raise LwbcError(f"{path}: is a {meta['kind']} checkpoint, not a student")
    config = dict(meta.get("train_config", {}))
    return {"path": meta["source"], "iteration": int(config.get("iteration", 0)), "history": [],
            "config": config, "parents": [], "encoder": meta.get("text_encoder"),
            "motions": str(config.get("motions", ""))}


def runs_encoder(run: dict[str, Any]) -> str:
    """The text encoder id a student run used (from its training state)."""
    return (run.get("encoder") or {}).get("id", "unknown")


def write_training_report(kind: str, runs: list[str], eval_dir: str | list[str], out: str,
                          shipped: str | None = None) -> dict[str, Any]:
    """``teacher --run DIR`` or ``students --run NAME=DIR ...`` with ``--eval DIR``, or ``progress --run
    DIR --eval DIR [--eval DIR ...]`` (one folder per evaluated snapshot); ``--out DIR``. Returns the
    page written and its figures."""
    evals = [eval_dir] if isinstance(eval_dir, str) else list(eval_dir)
    if kind != "progress":
        if len(evals) != 1:
            raise LwbcError(f"training-report {kind} takes exactly one --eval DIR")
        eval_dir = evals[0]
    else:
        eval_dir = evals  # type: ignore[assignment]
    if kind == "teacher":
        if len(runs) != 1:
            raise LwbcError("training-report teacher takes exactly one --run DIR")
        page = write_teacher_report(runs[0].split("=", 1)[-1], eval_dir, out, shipped=shipped)
    elif kind == "students":
        named = {}
        for entry in runs:
            if "=" not in entry:
                raise LwbcError(f"--run {entry!r}: students need NAME=DIR (e.g. cvae=training/cvae)")
            name, path = entry.split("=", 1)
            named[name] = path
        page = write_students_report(named, eval_dir, out)
    elif kind == "progress":
        from lwbc.analysis.progress import write_progress_page

        if len(runs) != 1:
            raise LwbcError("training-report progress takes exactly one --run DIR")
        page = write_progress_page(runs[0], eval_dir, out)
    else:
        raise LwbcError(f"unknown report kind {kind!r}; valid: teacher, students, progress")
    figures = sorted(p.name for p in page.parent.glob("*.png"))
    return {"report": str(page), "figures": figures}


def copy_eval_summary(eval_dir: str | Path, out_dir: str | Path) -> None:
    """Keep the evaluation's small files (summary.json, metrics.csv) beside the report."""
    for name in ("summary.json", "metrics.csv"):
        src = Path(eval_dir) / name
        if src.is_file():
            shutil.copy2(src, Path(out_dir) / name)
