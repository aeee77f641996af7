"""Latent structure of a CVAE student: mu collected over rollouts per command, scored with scikit-learn.

Every (command, seed) episode runs ``length_s`` seconds from the start clip's first frame; mu is
recorded at every control step. Metrics (one row per episode, so the bootstrap resamples episodes;
category = the command's category):

- ``silhouette``: mean :func:`sklearn.metrics.silhouette_samples` (Euclidean, labels = categories)
  of the episode's samples after the standing phase; the mean over episodes is the silhouette score;
- ``knn_accuracy``: fraction of the episode's samples whose category a k-NN classifier predicts
  correctly when trained on the *other* episodes (group k-fold by episode, so the highly
  correlated samples of one rollout never vote for themselves);
- ``mirror_distance`` (commands with a mirror): the left/right axis u is the unit mean of
  (centroid(a) - centroid(mirror a)) over all pairs; R reflects across the hyperplane through the
  mean of all centroids orthogonal to u; the value is ||centroid(episode) - R(centroid(mirror))||
  divided by the mean distance between the centroids of different commands (0: perfectly mirrored;
  about 1: no closer than an unrelated command);
- ``standing_distance``: distance of the episode's mean mu over the first ``standing_s`` seconds
  to the centroid of all such initial means, divided by the spread (mean distance of all samples to
  their overall centroid): below 1 when every motion starts from a common standing region.

Standing-phase samples are excluded from the category metrics because all commands share them.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lwbc.errors import LwbcError
from lwbc.eval.drive import (StudentAdapter, clip_index_of, experiment_rows, first_fall_steps, make_free_task,
                             rollout, steps_for)
from lwbc.eval.policies import EvalPolicy
from lwbc.eval.suite import LatentCfg
from lwbc.sim.randomization import RandomizationCfg

METRICS: tuple[str, ...] = ("silhouette", "knn_accuracy", "standing_distance")
MIRROR_METRIC = "mirror_distance"
DEFAULT_COMMANDS: tuple[tuple[str, str], ...] = (
    ("a person walks forward", "walk"), ("a person walks forward slowly", "walk"),
    ("a person walks backward", "walk"), ("a person raises the left hand", "raise_left"),
    ("a person waves the left hand", "raise_left"), ("a person raises the right hand", "raise_right"),
    ("a person waves the right hand", "raise_right"), ("a person claps", "clap"),
    ("a person claps above the head", "clap"))
LATENT_KEYS: tuple[str, ...] = ("mu", "command_index", "time_s", "commands", "categories", "mirror_of")
LATENTS_FORMAT_VERSION = 1
"""Written as the ``format_version`` array of every ``latents.npz``; files from before it was
written hold the same arrays and read as version 1."""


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
        np.savez(out, format_version=np.array(LATENTS_FORMAT_VERSION, np.int64), mu=self.mu.astype(np.float32), command_index=self.command_index.astype(np.int64),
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
            version = int(data["format_version"]) if "format_version" in data.files else 1
    except (OSError, ValueError) as err:
        raise LwbcError(f"{path}: cannot read the latents file ({err})") from err
    if version != LATENTS_FORMAT_VERSION:
        raise LwbcError(f"{path}: latents format_version {version}; this lwbc reads format_version "
                        f"{LATENTS_FORMAT_VERSION} (collect them again with lwbc tsne)")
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




def per_sample_silhouette(mu: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """(M,) silhouette of every sample; NaN when fewer than two labels."""
    from sklearn.metrics import silhouette_samples

    if len(np.unique(labels)) < 2 or len(np.unique(labels)) >= len(labels):
        return np.full(len(labels), np.nan)
    return silhouette_samples(mu, labels)


def knn_correct(mu: np.ndarray, labels: np.ndarray, groups: np.ndarray, k: int) -> np.ndarray:
    """(M,) 1.0 where a k-NN classifier trained on the other groups predicts the label; NaN if < 2 groups."""
    from sklearn.model_selection import GroupKFold, cross_val_predict
    from sklearn.neighbors import KNeighborsClassifier

    num_groups = len(np.unique(groups))
    if num_groups < 2 or len(np.unique(labels)) < 2:
        return np.full(len(labels), np.nan)
    cv = GroupKFold(n_splits=min(5, num_groups))
    smallest_train = min(len(train) for train, _ in cv.split(mu, labels, groups))
    clf = KNeighborsClassifier(n_neighbors=max(1, min(k, smallest_train)))
    pred = cross_val_predict(clf, mu, labels, groups=groups, cv=cv)
    return (pred == labels).astype(np.float64)


def mirror_reflection(centroids: np.ndarray, pairs: list[tuple[int, int]]) -> tuple[np.ndarray, np.ndarray]:
    """(u, origin) of the reflection that maps each command's centroid onto its mirror's (see module doc)."""
    diffs = np.stack([centroids[a] - centroids[b] for a, b in pairs])
    # orient every pair the same way (a pair may list right before left)
    ref = diffs[0]
    diffs = np.where((diffs @ ref)[:, None] < 0, -diffs, diffs)
    u = diffs.mean(axis=0)
    norm = np.linalg.norm(u)
    return (u / norm if norm > 0 else u), centroids.mean(axis=0)


def reflect(x: np.ndarray, u: np.ndarray, origin: np.ndarray) -> np.ndarray:
    """Reflection of points (..., Z) across the hyperplane through ``origin`` orthogonal to unit ``u``."""
    return x - 2.0 * ((x - origin) @ u)[..., None] * u


def mean_intercentroid_distance(centroids: np.ndarray) -> float:
    """Mean distance between distinct centroids (NaN below two)."""
    from scipy.spatial.distance import pdist

    return float(np.mean(pdist(centroids))) if len(centroids) >= 2 else float("nan")


def episode_ids(cfg: LatentCfg) -> list[str]:
    """Planned episode ids, seed-major."""
    return [f"latent:{text}#s{s}" for s in range(cfg.seeds) for _, text in cfg.commands]


def metrics_of(cfg: LatentCfg, text: str) -> tuple[str, ...]:
    """The metrics an episode of command ``text`` gets."""
    mirrored = any(text in pair for pair in cfg.mirrors)
    return METRICS + ((MIRROR_METRIC,) if mirrored else ())


def run_latent(cfg: LatentCfg, clips: list, policy: EvalPolicy, seed: int, randomization: RandomizationCfg,
               artifact_dir: Path, where: str, threads: int = 0) -> list[dict[str, object]]:
    """Collect mu per command; write ``latents.npz``; return the rows (none for non-CVAE students)."""
    adapter = StudentAdapter(policy)
    if not adapter.is_cvae:
        return []
    if not cfg.commands:
        raise LwbcError(f"{where}: [latent] needs commands")
    texts = [t for _, t in cfg.commands]
    cats = [c for c, _ in cfg.commands]
    start = clip_index_of(clips, cfg.start_clip, "[latent] start_clip")
    plan = [(s, k) for s in range(cfg.seeds) for k in range(len(texts))]
    task = make_free_task(clips, np.full(len(plan), start), seed, randomization, threads, policy=policy)
    try:
        emb = adapter.encode([texts[k] for _, k in plan])
        trace = rollout(task, adapter.text_controller(lambda t: emb), steps_for(cfg.length_s, task.dt_s))
    finally:
        task.close()
    if trace.latent is None:
        raise LwbcError(f"{policy.source}: the CVAE student reported no latent")
    n, steps, z = trace.latent.shape
    time_s = np.tile(trace.time_s - trace.dt_s, n)  # time at which each mu was used
    mu = trace.latent.reshape(n * steps, z)
    world = np.repeat(np.arange(n), steps)
    command = np.array([plan[w][1] for w in world])
    labels = np.array([cats[k] for k in command])
    moving = time_s >= cfg.standing_s
    sil, knn = np.full(len(mu), np.nan), np.full(len(mu), np.nan)
    if moving.any():
        sil[moving] = per_sample_silhouette(mu[moving], labels[moving])
        knn[moving] = knn_correct(mu[moving], labels[moving], world[moving], cfg.neighbors)
    centroids = np.stack([mu[command == k].mean(axis=0) for k in range(len(texts))])
    episode_centroids = np.stack([mu[world == w].mean(axis=0) for w in range(n)])
    scale = mean_intercentroid_distance(centroids)
    mirror_of = np.full(len(texts), -1)
    for a, b in cfg.mirrors:
        mirror_of[texts.index(a)], mirror_of[texts.index(b)] = texts.index(b), texts.index(a)
    pairs = [(texts.index(a), texts.index(b)) for a, b in cfg.mirrors]
    u, origin = mirror_reflection(centroids, pairs) if pairs else (None, None)
    initial = np.stack([mu[(world == w) & ~moving].mean(axis=0) if ((world == w) & ~moving).any()
                        else mu[world == w][0] for w in range(n)])
    spread = float(np.mean(np.linalg.norm(mu - mu.mean(axis=0), axis=1)))
    standing = np.linalg.norm(initial - initial.mean(axis=0), axis=1) / (spread if spread > 0 else np.nan)
    survived = first_fall_steps(trace.fallen)
    rows: list[dict[str, object]] = []
    for w, (s, k) in enumerate(plan):
        mine = world == w
        values = {"silhouette": float(np.nanmean(sil[mine])) if np.isfinite(sil[mine]).any() else float("nan"),
                  "knn_accuracy": float(np.nanmean(knn[mine])) if np.isfinite(knn[mine]).any() else float("nan"),
                  "standing_distance": float(standing[w])}
        if mirror_of[k] >= 0 and u is not None:
            target = reflect(centroids[mirror_of[k]], u, origin)
            values[MIRROR_METRIC] = float(np.linalg.norm(episode_centroids[w] - target) / scale)
        rows += experiment_rows(f"latent:{texts[k]}#s{s}", texts[k], clips[start].name, str(clips[start].difficulty),
                               s, texts[k], int(survived[w]), bool(trace.fallen[w].any()), cats[k], values)
    Latents(mu, command, time_s, texts, cats, [int(m) for m in mirror_of]).save(artifact_dir / "latents.npz")
    return rows


__all__ = ["METRICS", "MIRROR_METRIC", "DEFAULT_COMMANDS", "LATENT_KEYS", "Latents", "read_latents", "mirror_indices",
           "command_category", "per_sample_silhouette", "knn_correct", "mirror_reflection", "reflect",
           "mean_intercentroid_distance", "episode_ids", "metrics_of", "run_latent"]
