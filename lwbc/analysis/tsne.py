"""The CVAE latent space from saved latents: measure their structure, draw their t-SNE.

Latents come from a result folder (``artifacts/<policy>/latents.npz``, written by ``lwbc eval``)
or from :func:`lwbc.eval.latent.collect_latents` (rollouts, run by the evaluation stage); the
format is :class:`lwbc.eval.latent.Latents`.

Structure numbers (all in latent space, not the embedding, which t-SNE distorts):

- ``silhouette``: mean silhouette of the points after the first :data:`STANDING_S` seconds,
  labelled by category (1: tight, separated clusters; ~0: no structure) -- the same kernel and the
  same standing-phase exclusion as the latent experiment's ``silhouette`` (:mod:`lwbc.eval.latent`),
  so the two numbers measure one thing;
- ``standing_spread_ratio``: mean distance to the overall centroid of the points of the first
  :data:`STANDING_S` seconds over that of the later points (< 1: episodes start from a shared
  "standing" region, as the paper observes);
- per mirror pair, the distance between the two commands' centroids relative to the mean
  distance between all command centroids (``relative_distance``), and the experiment's mirror
  distance at the centroid level (``mirror_distance``: one centroid against the reflection of the
  other across the left/right hyperplane, :func:`lwbc.eval.latent.mirror_reflection`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from lwbc.errors import LwbcError
from lwbc.eval.latent import Latents, mirror_reflection, per_sample_silhouette, reflect

TSNE_SEED = 0
MAX_POINTS = 1500
"""t-SNE is quadratic in the points; longer collections are subsampled evenly (deterministic)."""
STANDING_S = 0.5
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
    keep = subsample(len(latents.mu))
    keep = keep[latents.time_s[keep] >= STANDING_S]  # every command shares the standing phase
    mu, idx = latents.mu[keep], latents.command_index[keep]
    labels = np.array(latents.categories)[idx] if len(idx) else np.array([], str)
    out: dict[str, Any] = {"points": int(len(latents.mu)), "commands": len(latents.commands),
                           "categories": sorted(set(latents.categories))}
    silhouettes = per_sample_silhouette(mu, labels) if len(labels) else np.array([])
    out["silhouette"] = float(silhouettes.mean()) if np.isfinite(silhouettes).any() else None
    centre = latents.mu.mean(axis=0) if len(latents.mu) else np.zeros(latents.mu.shape[1])
    dist = np.linalg.norm(latents.mu - centre, axis=1)
    early = latents.time_s < STANDING_S
    out["standing_spread_ratio"] = (float(dist[early].mean() / max(dist[~early].mean(), 1e-12))
                                    if early.any() and (~early).any() else None)
    present = [k for k in range(len(latents.commands)) if (latents.command_index == k).any()]
    cents = {k: latents.mu[latents.command_index == k].mean(axis=0) for k in present}
    pairwise = [np.linalg.norm(cents[a] - cents[b]) for i, a in enumerate(present) for b in present[i + 1:]]
    scale = float(np.mean(pairwise)) if pairwise else float("nan")
    mirrored = [(a, b) for a, b in enumerate(latents.mirror_of) if b > a and a in cents and b in cents]
    reflection = (mirror_reflection(np.stack([cents[k] for k in present]),
                                    [(present.index(a), present.index(b)) for a, b in mirrored])
                  if mirrored else None)
    pairs = []
    for a, b in mirrored:
        d = float(np.linalg.norm(cents[a] - cents[b]))
        mirror_d = float(np.linalg.norm(cents[a] - reflect(cents[b], *reflection))) if reflection else float("nan")
        pairs.append({"command": latents.commands[a], "mirror": latents.commands[b], "centroid_distance": d,
                      "relative_distance": d / scale if scale > 0 else None,
                      "mirror_distance": mirror_d / scale if scale > 0 else None})
    out["mirror_pairs"] = pairs
    return out


def find_latents(source: str | Path, policy: str | None = None) -> Path:
    """``latents.npz`` itself, or the one of a result folder (first CVAE policy unless ``policy``)."""
    path = Path(source)
    if path.is_file() and path.suffix == ".npz":
        return path
    from lwbc.eval.results import read_result

    result = read_result(path)
    names = [p["name"] for p in result.policies if policy in (None, p["name"])]
    found = [f for f in (result.artifact(n, "latents.npz") for n in names) if f is not None]
    if not found:
        raise LwbcError(f"{path}: no artifacts/<policy>/latents.npz for {policy or 'any policy'} (latents are "
                        "collected for CVAE students by suites with a latent experiment)")
    return found[0]


def tsne_figure(latents: Latents, out_png: str | Path, source: str) -> dict[str, Any]:
    """Draw the t-SNE figure of ``latents`` (subsampled evenly) into ``out_png``; returns its path,
    where the latents came from, the points drawn and :func:`latent_structure`."""
    from lwbc.analysis.plots import plot_tsne

    keep = subsample(len(latents.mu))
    embedding = embed_latents(latents.mu[keep])
    png = plot_tsne(embedding, latents.command_index[keep], latents.commands, latents.categories,
                    latents.mirror_of, out_png)
    return {"out": str(png), "source": source, "tsne_points": int(len(keep)), **latent_structure(latents)}


__all__ = ["TSNE_SEED", "MAX_POINTS", "STANDING_S", "subsample", "embed_latents", "latent_structure",
           "find_latents", "tsne_figure"]
