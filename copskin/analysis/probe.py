"""Linear probing of policy latents (the paper's Table: RMSE and r² of ball position/velocity).

Ridge regression ``y ≈ W z + c`` from the latent ``z ∈ R^H`` at each alive step to the task
state ``y`` (paper: ball x/y position and velocity). Latents are standardised with the training
set's mean and deviation; the ridge strength ``α`` is chosen by k-fold cross-validation over
*trajectories* (steps of one trajectory never sit on both sides of a split, so temporal
correlation cannot leak). Scores on the held-out test trajectories:
``RMSE = sqrt(mean((ŷ − y)²))`` and ``r² = 1 − Σ(ŷ − y)² / Σ(y − ȳ)²`` (ȳ: the test mean),
per state.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .latents import LatentSet

__all__ = ["Probe", "fit_probe", "probe_scores", "ridge_fit", "r2_score"]

DEFAULT_ALPHAS = (1e-3, 1e-2, 1e-1, 1.0, 10.0, 100.0, 1e3)


def ridge_fit(x: np.ndarray, y: np.ndarray, alpha: float) -> tuple[np.ndarray, np.ndarray]:
    """``(W (H, S), c (S,))`` minimising ``‖x W + c − y‖² + α ‖W‖²`` (intercept not penalised)."""
    xm, ym = x.mean(0), y.mean(0)
    xc, yc = x - xm, y - ym
    h = xc.shape[1]
    w = np.linalg.solve(xc.T @ xc + alpha * np.eye(h), xc.T @ yc)
    return w, ym - xm @ w


def r2_score(pred: np.ndarray, true: np.ndarray) -> np.ndarray:
    """Coefficient of determination per column: ``1 − SS_res / SS_tot``."""
    ss_res = ((pred - true) ** 2).sum(0)
    ss_tot = ((true - true.mean(0)) ** 2).sum(0)
    return 1.0 - ss_res / np.maximum(ss_tot, 1e-300)


def _flatten(ds: LatentSet) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    mask = ds.alive
    traj = np.broadcast_to(np.arange(ds.num_trajectories)[:, None], mask.shape)[mask]
    return ds.latents[mask].astype(np.float64), ds.states[mask], traj


@dataclass
class Probe:
    """A fitted linear probe: standardisation, weights, the chosen ``alpha``."""

    mean: np.ndarray
    scale: np.ndarray
    weight: np.ndarray
    bias: np.ndarray
    alpha: float
    state_names: tuple[str, ...]
    cv_r2: dict = field(default_factory=dict)  # alpha -> mean held-out r² of the CV folds

    def predict(self, latents: np.ndarray) -> np.ndarray:
        """``(..., H)`` latents → ``(..., S)`` predicted states."""
        return ((np.asarray(latents, np.float64) - self.mean) / self.scale) @ self.weight + self.bias


def _fold_stats(x: np.ndarray, y: np.ndarray, f: np.ndarray, folds: int):
    """Per fold ``k``: count, ``Σx``, ``Σy``, ``Σxxᵀ``, ``Σxyᵀ``, ``Σy²`` (one pass over the data)."""
    out = []
    for k in range(folds):
        xk, yk = x[f == k], y[f == k]
        out.append((len(xk), xk.sum(0), yk.sum(0), xk.T @ xk, xk.T @ yk, (yk ** 2).sum(0)))
    return out


def _ridge_from_stats(n, sx, sy, sxx, sxy, alpha):
    """:func:`ridge_fit` from sufficient statistics (centring done algebraically)."""
    xm, ym = sx / n, sy / n
    cxx = sxx - n * np.outer(xm, xm)
    cxy = sxy - n * np.outer(xm, ym)
    w = np.linalg.solve(cxx + alpha * np.eye(len(xm)), cxy)
    return w, ym - xm @ w


def fit_probe(train: LatentSet, alphas=DEFAULT_ALPHAS, folds: int = 5, seed: int = 0) -> Probe:
    """Fit a ridge probe on ``train``, choosing ``alpha`` by trajectory-wise k-fold CV (mean over
    folds and states of the held-out fold's r²). The folds' Gram matrices are computed once
    and combined per split, so the cost is one pass over the data plus a ``H × H`` solve per
    (alpha, fold)."""
    if folds < 2 or folds > train.num_trajectories:
        raise ValueError(f"folds: expected 2..{train.num_trajectories} (trajectories), got {folds}")
    if not alphas or any(not a > 0 for a in alphas):
        raise ValueError(f"alphas: expected positive ridge strengths, got {alphas}")
    x, y, traj = _flatten(train)
    mean, scale = x.mean(0), x.std(0) + 1e-8
    xs = (x - mean) / scale
    order = np.random.default_rng(seed).permutation(train.num_trajectories)
    fold_of = np.empty(train.num_trajectories, int)
    fold_of[order] = np.arange(train.num_trajectories) % folds
    f = fold_of[traj]
    stats = _fold_stats(xs, y, f, folds)
    total = [sum(s[i] for s in stats) for i in range(6)]
    best, best_score, cv = alphas[0], -np.inf, {}
    for a in alphas:
        scores = []
        for k in range(folds):
            nk, sxk, syk, sxxk, sxyk, syyk = stats[k]
            if nk == 0:
                continue
            w, c = _ridge_from_stats(total[0] - nk, total[1] - sxk, total[2] - syk, total[3] - sxxk,
                                     total[4] - sxyk, a)
            # held-out residuals from the fold's statistics: Σ(xw + c − y)² expanded
            pred_sq = np.einsum("hs,hg,gs->s", w, sxxk, w) + 2 * c * (sxk @ w) + nk * c ** 2
            cross = np.einsum("hs,hs->s", w, sxyk) + c * syk
            ss_res = pred_sq - 2 * cross + syyk
            ss_tot = syyk - syk ** 2 / nk
            scores.append((1.0 - ss_res / np.maximum(ss_tot, 1e-300)).mean())
        cv[float(a)] = float(np.mean(scores)) if scores else -np.inf
        if cv[float(a)] > best_score:
            best, best_score = a, cv[float(a)]
    w, c = _ridge_from_stats(*total[:5], best)
    return Probe(mean, scale, w, c, float(best), train.state_names, cv)


def probe_scores(probe: Probe, test: LatentSet) -> dict[str, dict[str, float]]:
    """``{state: {"rmse": ..., "r2": ...}}`` on the alive steps of ``test``."""
    x, y, _ = _flatten(test)
    pred = probe.predict(x)
    rmse = np.sqrt(((pred - y) ** 2).mean(0))
    r2 = r2_score(pred, y)
    return {n: {"rmse": float(rmse[i]), "r2": float(r2[i])} for i, n in enumerate(test.state_names)}


def plot_probe(probe: Probe, rollout: LatentSet, path, index: int = 0):
    """Predicted against true state over one rollout (one panel per state); PNG at ``path``."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from copskin.analysis.sensor_plots import _save

    if not 0 <= index < rollout.num_trajectories:
        raise ValueError(f"index: expected a trajectory in [0, {rollout.num_trajectories}), got {index}")
    alive = rollout.alive[index]
    if not alive.any():
        raise ValueError(f"index: trajectory {index} has no alive step")
    t = np.flatnonzero(alive) * rollout.dt
    pred = probe.predict(rollout.latents[index][alive])
    true = rollout.states[index][alive]
    names = rollout.state_names
    fig, axes = plt.subplots(1, len(names), figsize=(3.2 * len(names), 2.8), squeeze=False)
    for i, (ax, name) in enumerate(zip(axes[0], names)):
        ax.plot(t, true[:, i], color="k", lw=1.5, label="true")
        ax.plot(t, pred[:, i], color="tab:orange", lw=1.2, label="probe")
        unit = "m/s" if name.split("_")[-1].startswith("v") else "m" if name.startswith("ball_") else ""
        ax.set_title(f"{name} ({unit})" if unit else name, fontsize=9)
        ax.set_xlabel("t (s)")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(f"linear probe of the policy latent (ridge α = {probe.alpha:g})", fontsize=10)
    fig.tight_layout()
    return _save(fig, path)
