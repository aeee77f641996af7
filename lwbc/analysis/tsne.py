"""The CVAE latent space: read or collect latent means, measure their structure, draw their t-SNE.

Latents come either from a result folder (``artifacts/<policy>/latents.npz``, written by
``lwbc eval``) or from rolling a CVAE student out on a ``commands`` suite here: every control
step's latent mean is kept with its command and time. The paper's figure shows nine commands
of four categories (walking, raising the left or the right hand, clapping); without ``--suite``
those are the commands run (:data:`DEFAULT_COMMANDS`).

Structure numbers (all in latent space, not the embedding, which t-SNE distorts):

- ``silhouette``: scikit-learn's silhouette score of the points labelled by category (1: tight,
  separated clusters; ~0: no structure);
- ``standing_spread_ratio``: mean distance to the overall centroid of the points of the first
  :data:`STANDING_S` seconds over that of the later points (< 1: episodes start from a shared
  "standing" region, as the paper observes);
- per mirror pair, the distance between the two commands' centroids relative to the mean
  distance between all command centroids.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from lwbc.errors import LwbcError

TSNE_SEED = 0
MAX_POINTS = 1500
"""t-SNE is quadratic in the points; longer collections are subsampled evenly (deterministic)."""
STANDING_S = 0.5
DEFAULT_COMMANDS: tuple[tuple[str, str], ...] = (
    ("a person walks forward", "walk"), ("a person walks forward slowly", "walk"),
    ("a person walks backward", "walk"), ("a person raises the left hand", "raise_left"),
    ("a person waves the left hand", "raise_left"), ("a person raises the right hand", "raise_right"),
    ("a person waves the right hand", "raise_right"), ("a person claps", "clap"),
    ("a person claps above the head", "clap"))
LATENT_KEYS: tuple[str, ...] = ("mu", "command_index", "time_s", "commands", "categories", "mirror_of")


@dataclass(frozen=True)
class Latents:
    """Latent means collected over rollouts (the ``latents.npz`` contract)."""

    mu: np.ndarray
    """(M, Z) CVAE means."""
    command_index: np.ndarray
    """(M,) which command each mean was produced under."""
    time_s: np.ndarray
    """(M,) time within its episode."""
    commands: list[str]
    categories: list[str]
    mirror_of: list[int]
    """Index of each command's mirror command, -1 if none."""

    def save(self, path: str | Path) -> Path:
        """Write the arrays with ``np.savez`` (no pickles)."""
        out = Path(path)
        out.parent.mkdir(parents=True, exist_ok=True)
        np.savez(out, mu=self.mu.astype(np.float32), command_index=self.command_index.astype(np.int64),
                 time_s=self.time_s.astype(np.float64), commands=np.array(self.commands, dtype=str),
                 categories=np.array(self.categories, dtype=str), mirror_of=np.array(self.mirror_of, np.int64))
        return out


def read_latents(path: str | Path) -> Latents:
    """Read and check a ``latents.npz`` file."""
    try:
        with np.load(path, allow_pickle=False) as data:
            missing = [k for k in LATENT_KEYS if k not in data.files]
            if missing:
                raise LwbcError(f"{path}: not a latents file: missing {', '.join(missing)} "
                                f"(expected {', '.join(LATENT_KEYS)})")
            arrays = {k: data[k] for k in LATENT_KEYS}
    except (OSError, ValueError) as err:
        raise LwbcError(f"{path}: cannot read the latents file ({err})") from err
    mu, idx, k = arrays["mu"], arrays["command_index"].astype(np.int64), len(arrays["commands"])
    if mu.ndim != 2 or idx.shape != (len(mu),) or arrays["time_s"].shape != (len(mu),):
        raise LwbcError(f"{path}: mu must be (M, Z) with command_index and time_s (M,), got {mu.shape}, "
                        f"{idx.shape}, {arrays['time_s'].shape}")
    if len(arrays["categories"]) != k or len(arrays["mirror_of"]) != k or (len(idx) and not 0 <= idx.min()
                                                                           <= idx.max() < k):
        raise LwbcError(f"{path}: commands, categories and mirror_of must have one entry per command ({k}) "
                        "and command_index must index them")
    return Latents(mu.astype(np.float64), idx, arrays["time_s"].astype(np.float64),
                   [str(c) for c in arrays["commands"]], [str(c) for c in arrays["categories"]],
                   [int(m) for m in arrays["mirror_of"]])


def _swap_sides(text: str) -> str:
    return re.sub(r"\b(left|right)\b", lambda m: "right" if m.group(1) == "left" else "left", text)


def mirror_indices(commands: list[str]) -> list[int]:
    """For each command, the index of the command with left and right swapped (-1 if there is none)."""
    lookup = {c: i for i, c in enumerate(commands)}
    return [lookup.get(_swap_sides(c), -1) if _swap_sides(c) != c else -1 for c in commands]


def command_category(text: str) -> str:
    """A command's motion category by keyword: walk, raise_left, raise_right, clap, or other."""
    words = set(re.findall(r"[a-z]+", text.lower()))
    if words & {"clap", "claps", "clapping"}:
        return "clap"
    for side in ("left", "right"):
        if side in words and words & {"hand", "hands", "arm", "arms", "raise", "raises", "wave", "waves", "lift"}:
            return f"raise_{side}"
    if words & {"walk", "walks", "walking", "run", "runs", "jog", "jogs", "step", "steps", "forward", "backward"}:
        return "walk"
    return "other"


def subsample(num_points: int, max_points: int = MAX_POINTS) -> np.ndarray:
    """Evenly spaced indices of at most ``max_points`` out of ``num_points`` (all when fewer)."""
    if num_points <= max_points:
        return np.arange(num_points)
    return np.unique(np.linspace(0, num_points - 1, max_points).round().astype(np.int64))


def embed_latents(mu: np.ndarray, seed: int = TSNE_SEED) -> np.ndarray:
    """2-D t-SNE embedding of latent means (scikit-learn, PCA init, fixed seed)."""
    from sklearn.manifold import TSNE
    from threadpoolctl import threadpool_limits

    x = np.asarray(mu, np.float64)
    if len(x) < 3:
        raise LwbcError(f"t-SNE needs at least 3 latent points, got {len(x)}")
    perplexity = float(min(30.0, (len(x) - 1) / 3.0))
    # one thread: the Barnes-Hut gradient's OpenMP threads spin-wait on a busy machine (measured
    # 40x slower on 2 shared cores), and a single thread also fixes the summation order
    with threadpool_limits(1):
        return TSNE(n_components=2, perplexity=perplexity, init="pca", random_state=seed).fit_transform(x)


def latent_structure(latents: Latents) -> dict[str, Any]:
    """Silhouette by category, standing-phase spread ratio and mirror-pair distances (see module doc)."""
    from sklearn.metrics import silhouette_score

    keep = subsample(len(latents.mu))
    mu, idx = latents.mu[keep], latents.command_index[keep]
    labels = np.array(latents.categories)[idx] if len(idx) else np.array([], str)
    out: dict[str, Any] = {"points": int(len(latents.mu)), "commands": len(latents.commands),
                           "categories": sorted(set(latents.categories))}
    ok = 2 <= len(set(labels)) < len(labels)
    out["silhouette"] = float(silhouette_score(mu, labels, random_state=TSNE_SEED)) if ok else None
    centre = latents.mu.mean(axis=0) if len(latents.mu) else np.zeros(latents.mu.shape[1])
    dist = np.linalg.norm(latents.mu - centre, axis=1)
    early = latents.time_s < STANDING_S
    out["standing_spread_ratio"] = (float(dist[early].mean() / max(dist[~early].mean(), 1e-12))
                                    if early.any() and (~early).any() else None)
    present = [k for k in range(len(latents.commands)) if (latents.command_index == k).any()]
    cents = {k: latents.mu[latents.command_index == k].mean(axis=0) for k in present}
    pairwise = [np.linalg.norm(cents[a] - cents[b]) for i, a in enumerate(present) for b in present[i + 1:]]
    scale = float(np.mean(pairwise)) if pairwise else float("nan")
    pairs = []
    for a, b in enumerate(latents.mirror_of):
        if b > a and a in cents and b in cents:
            d = float(np.linalg.norm(cents[a] - cents[b]))
            pairs.append({"command": latents.commands[a], "mirror": latents.commands[b], "centroid_distance": d,
                          "relative_distance": d / scale if scale > 0 else None})
    out["mirror_pairs"] = pairs
    return out


def collect_latents(policy: str, suite: str | None = None, motions: str = "builtin", threads: int = 0) -> Latents:
    """Roll a CVAE student out on a ``commands`` suite (default: :data:`DEFAULT_COMMANDS`); keep every mean."""
    from lwbc.eval.policies import EvalPolicy, load_eval_policy
    from lwbc.eval.runner import batches, plan_episodes, run_batch
    from lwbc.eval.suite import load_suite, parse_suite
    from lwbc.robot.g1 import make_g1_cfg
    from lwbc.train.run import resolve_motions

    if suite is None:
        listed = ", ".join(f'"{c}"' for c, _ in DEFAULT_COMMANDS)
        cfg = parse_suite(f'format_version = 1\nname = "tsne"\n[episodes]\nsource = "commands"\nlength_s = 4.0\n'
                          f'commands = [{listed}]\n[perturbations]\nrandomization = false\npushes = false\n'
                          '[metrics]\nnames = ["success"]\n', "<default t-SNE commands>")
    else:
        cfg = load_suite(suite)
    if cfg.episodes.source != "commands":
        raise LwbcError(f"{cfg.source_path or cfg.name}: t-SNE needs a suite whose [episodes] source is "
                        "'commands' (the student follows text commands)")
    inner = load_eval_policy(policy)
    if inner.kind != "cvae":
        raise LwbcError(f"{policy}: a {inner.kind} policy has no latent space; t-SNE needs a CVAE student")
    clips, _ = resolve_motions(motions)
    commands = list(cfg.episodes.commands)
    known = dict(DEFAULT_COMMANDS)
    categories = [known.get(c) or command_category(c) for c in commands]

    class _Tap(EvalPolicy):
        """Delegates to the student and keeps the latent mean behind every step's targets."""

        needs_text, kind = True, "cvae"

        def start(self, task: Any, texts: list[str]) -> None:
            inner.start(task, texts)
            self.steps: list[np.ndarray] = []

        def targets(self, task: Any) -> np.ndarray:
            out = inner.targets(task)
            self.steps.append(np.array(inner.latent(), np.float64))
            return out

    tap = _Tap(inner.name, inner.source, inner.sha256)
    dt_s = 1.0 / make_g1_cfg().control_hz
    mu, idx, time_s = [], [], []
    for k, batch in enumerate(batches(plan_episodes(cfg, clips, dt_s), cfg.episodes.max_worlds)):
        ended = {e.episode_id: steps for e, steps, _, _ in run_batch(cfg, clips, tap, batch,
                                                                     cfg.episodes.base_seed + k, threads)}
        trace = np.stack(tap.steps, axis=1)  # (worlds, T, Z)
        for w, episode in enumerate(batch):
            n = ended[episode.episode_id]
            mu.append(trace[w, :n])
            idx.append(np.full(n, commands.index(episode.command)))
            time_s.append(np.arange(n) * dt_s)
    return Latents(np.concatenate(mu), np.concatenate(idx), np.concatenate(time_s), commands, categories,
                   mirror_indices(commands))


def find_latents(source: str | Path, policy: str | None = None) -> Path:
    """``latents.npz`` itself, or the one of a result folder (first CVAE policy unless ``policy``)."""
    path = Path(source)
    if path.is_file() and path.suffix == ".npz":
        return path
    from lwbc.analysis.report import read_result

    result = read_result(path)
    names = [p["name"] for p in result.policies if policy in (None, p["name"])]
    found = [f for f in (result.artifact(n, "latents.npz") for n in names) if f is not None]
    if not found:
        raise LwbcError(f"{path}: no artifacts/<policy>/latents.npz for {policy or 'any policy'} (latents are "
                        "collected for CVAE students by suites with a latent experiment)")
    return found[0]


def run_tsne(policy: str, suite: str | None, out_png: str | Path, motions: str = "builtin") -> dict[str, Any]:
    """t-SNE figure of a CVAE's latents (from a result folder / ``latents.npz``, or collected now)."""
    from lwbc.analysis.plots import plot_tsne
    from lwbc.outputs import check_output_file

    out_png = check_output_file(out_png, "--out", (".png",), inputs=[policy, suite])
    source = Path(policy)
    if source.is_dir() or source.suffix == ".npz":
        latents_path = find_latents(source)
        latents = read_latents(latents_path)
        origin = str(latents_path)
    else:
        latents = collect_latents(policy, suite, motions)
        origin = f"rollouts of {policy} on {suite or 'the default t-SNE commands'}"
    keep = subsample(len(latents.mu))
    embedding = embed_latents(latents.mu[keep])
    png = plot_tsne(embedding, latents.command_index[keep], latents.commands, latents.categories,
                    latents.mirror_of, out_png)
    return {"out": str(png), "source": origin, "tsne_points": int(len(keep)), **latent_structure(latents)}


__all__ = ["TSNE_SEED", "MAX_POINTS", "STANDING_S", "DEFAULT_COMMANDS", "LATENT_KEYS", "Latents", "read_latents",
           "mirror_indices", "command_category", "subsample", "embed_latents", "latent_structure",
           "collect_latents", "find_latents", "run_tsne"]
