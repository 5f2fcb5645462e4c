"""Latent clusters by a task variable (the paper: GRU latents of three ball masses).

At each control step ``t`` the latents ``z_t`` of all trajectories alive at ``t`` are grouped
by their label (the ball mass). The silhouette coefficient of that grouping,
``s = mean_i (b_i − a_i) / max(a_i, b_i)`` with ``a_i`` the mean Euclidean distance of point
``i`` to the other points of its own group and ``b_i`` the smallest mean distance to another
group, says how separated the groups are: ≈ 1 well separated, ≈ 0 mixed. PCA (from the SVD
of the centred latents of every alive step) gives the 2-D views of the paper's figure.
"""

from __future__ import annotations

import numpy as np

from .latents import LatentSet

__all__ = ["silhouette", "silhouette_over_time", "pca", "plot_clusters"]


def silhouette(points: np.ndarray, labels: np.ndarray) -> float:
    """Mean silhouette coefficient of ``points (n, d)`` grouped by ``labels (n,)``.

    Points alone in their group score 0 (the usual convention). Needs ≥ 2 groups."""
    points = np.asarray(points, np.float64)
    labels = np.asarray(labels)
    groups = np.unique(labels)
    if len(groups) < 2:
        raise ValueError(f"labels: expected at least 2 groups, got {len(groups)}")
    d = np.sqrt(np.maximum(((points[:, None, :] - points[None, :, :]) ** 2).sum(-1), 0.0))
    member = labels[None, :] == groups[:, None]  # (G, n)
    counts = member.sum(1)
    sums = d @ member.T  # (n, G): total distance to each group
    own = np.searchsorted(groups, labels)
    n_own = counts[own] - 1
    a = np.where(n_own > 0, sums[np.arange(len(points)), own] / np.maximum(n_own, 1), 0.0)
    mean_other = sums / counts[None, :]
    mean_other[np.arange(len(points)), own] = np.inf
    b = mean_other.min(1)
    s = np.where(n_own > 0, (b - a) / np.maximum(np.maximum(a, b), 1e-300), 0.0)
    return float(s.mean())


def silhouette_over_time(ds: LatentSet, min_per_group: int = 2, require_all: bool = False) -> np.ndarray:
    """``(T,)`` silhouette of the latents at each step, grouped by ``ds.labels``, over the
    trajectories alive at that step (groups with fewer than ``min_per_group`` alive
    trajectories are left out). NaN where fewer than two groups remain, or (``require_all``)
    where any group of the whole set has fewer than ``min_per_group`` alive trajectories."""
    if ds.labels is None:
        raise ValueError("ds.labels: the cluster analysis needs a label per trajectory (e.g. mass)")
    if int(min_per_group) < 2:
        raise ValueError(f"min_per_group: expected >= 2 (a silhouette needs pairs), got {min_per_group}")
    all_groups = np.unique(ds.labels)
    out = np.full(ds.latents.shape[1], np.nan)
    for t in range(ds.latents.shape[1]):
        alive = ds.alive[:, t]
        labels = ds.labels[alive]
        groups, counts = np.unique(labels, return_counts=True)
        full = groups[counts >= min_per_group]
        if require_all and len(full) < len(all_groups):
            continue
        keep = np.isin(labels, full)
        if len(full) >= 2:
            out[t] = silhouette(ds.latents[alive, t][keep], labels[keep])
    return out


def pca(x: np.ndarray, k: int = 2) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(mean (d,), components (k, d), explained variance ratio (k,))`` of ``x (n, d)``."""
    x = np.asarray(x, np.float64)
    mean = x.mean(0)
    _, s, vt = np.linalg.svd(x - mean, full_matrices=False)
    var = s ** 2
    return mean, vt[:k], var[:k] / var.sum()


def plot_clusters(ds: LatentSet, path, times_s=(0.5, 1.5, 3.0, 4.5), label_name: str = "mass (kg)",
                  silhouette_pca: np.ndarray | None = None, sil: np.ndarray | None = None):
    """PCA scatter of the latents at several times (``times_s``, s; clamped to the recorded
    steps), coloured by label, and the silhouette over time (and ``silhouette_pca``, the
    silhouette in the PCA plane, if given); PNG at ``path``. Only alive steps are drawn."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from copskin.analysis.sensor_plots import _save

    if not ds.alive.any():
        raise ValueError("ds.alive: no alive step to plot")
    mean, comp, ratio = pca(ds.latents[ds.alive], 2)
    sil = silhouette_over_time(ds) if sil is None else np.asarray(sil)
    steps = [min(int(round(t / ds.dt)), ds.latents.shape[1] - 1) for t in times_s]
    fig, axes = plt.subplots(1, len(steps) + 1, figsize=(3.2 * (len(steps) + 1), 3.0))
    groups = np.unique(ds.labels)
    colors = plt.cm.viridis(np.linspace(0, 0.9, len(groups)))
    for ax, step in zip(axes[:-1], steps):
        alive = ds.alive[:, step]
        z = (ds.latents[alive, step] - mean) @ comp.T
        for g, c in zip(groups, colors):
            m = ds.labels[alive] == g
            ax.scatter(z[m, 0], z[m, 1], s=6, color=c, label=f"{g:g}")
        s_txt = "–" if not np.isfinite(sil[step]) else f"{sil[step]:.2f}"
        ax.set_title(f"t = {step * ds.dt:.2f} s, s = {s_txt} ({int(alive.sum())} alive)", fontsize=9)
        if not alive.any():
            ax.text(0.5, 0.5, "no trajectory alive", ha="center", va="center", transform=ax.transAxes, fontsize=8)
        ax.set_xlabel(f"PC1 ({ratio[0]:.0%})")
        ax.set_ylabel(f"PC2 ({ratio[1]:.0%})")
    axes[0].legend(title=label_name, fontsize=7, title_fontsize=7)
    t = np.arange(len(sil)) * ds.dt
    axes[-1].plot(t, sil, color="k", label="latent")
    if silhouette_pca is not None:
        axes[-1].plot(t, silhouette_pca, color="tab:orange", lw=1, label="PC1–2")
        axes[-1].legend(fontsize=7)
    axes[-1].set_xlim(0, t[-1] if len(t) > 1 else 1)
    axes[-1].set_xlabel("t (s)")
    axes[-1].set_ylabel("silhouette")
    axes[-1].set_ylim(-0.2, 1.0)
    fig.tight_layout()
    return _save(fig, path)
