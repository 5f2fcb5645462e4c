"""Training curves like the paper's training figure (:func:`plot_runs`; ``copskin plot RUNS...``,
:mod:`copskin.cli.plot`).

Mean episode reward (rsl-rl's mean over the last 100 finished episodes, logged each
iteration in ``metrics.jsonl``) against environment steps, one curve per representation
(runs with the same representation and architecture pooled over seeds): the line is the mean
over seeds, the band ± one standard deviation. Seeds are compared on a common step grid
(linear interpolation, up to the shortest run of the group). Iterations before a run's first
finished episode have no reward and are skipped. Writes a PNG (matplotlib, Agg).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

__all__ = ["load_curve", "group_curves", "plot_runs"]


def load_curve(run_dir, key: str = "mean_reward") -> tuple[np.ndarray, np.ndarray]:
    """``(env_steps, values)`` of one run's ``metrics.jsonl`` (iterations with a value, in
    iteration order; a repeated iteration keeps its last line)."""
    path = Path(run_dir) / "metrics.jsonl"
    if not path.exists():
        raise ValueError(f"plot run: expected {path} (a training run directory)")
    by_it: dict[int, dict] = {}
    for line in path.read_text().splitlines():
        if not line.strip():
            continue
        try:
            row = json.loads(line)
        except json.JSONDecodeError:  # a line cut by a crash
            continue
        # a run killed after its last checkpoint and resumed logs those iterations again:
        # the later line (the resumed run's) wins
        by_it[int(row["iteration"])] = row
    steps, vals = [], []
    for it in sorted(by_it):
        row = by_it[it]
        v = row.get(key) if key in row else row.get("episode", {}).get(key)
        if v is not None:
            steps.append(row["env_steps"])
            vals.append(v)
    return np.asarray(steps, dtype=float), np.asarray(vals, dtype=float)


def _label(run_dir) -> str:
    from .config import RunConfig

    cfg = RunConfig.load(Path(run_dir) / "run.yaml")
    return cfg.obs if cfg.arch == "gru" else f"{cfg.obs} (mlp{cfg.history})"


def group_curves(runs, key: str = "mean_reward", points: int = 200) -> dict[str, dict]:
    """``label -> {"steps", "mean", "std", "seeds"}`` on a common grid per label."""
    groups: dict[str, list] = {}
    for r in runs:
        s, v = load_curve(r, key)
        if len(s) >= 2:
            groups.setdefault(_label(r), []).append((s, v))
    out = {}
    for label, curves in groups.items():
        lo = max(c[0][0] for c in curves)
        hi = min(c[0][-1] for c in curves)
        if hi <= lo:
            continue
        grid = np.linspace(lo, hi, points)
        ys = np.stack([np.interp(grid, s, v) for s, v in curves])
        out[label] = {"steps": grid, "mean": ys.mean(0), "std": ys.std(0), "seeds": len(curves)}
    return out


def plot_runs(runs, out, key: str = "mean_reward", title: str | None = None) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    curves = group_curves(runs, key)
    if not curves:
        raise ValueError("plot runs: no run has at least two logged values of " + key)
    fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=120)
    for label, c in sorted(curves.items()):
        line, = ax.plot(c["steps"], c["mean"], label=f"{label} (n={c['seeds']})")
        ax.fill_between(c["steps"], c["mean"] - c["std"], c["mean"] + c["std"], color=line.get_color(), alpha=0.2)
    ax.set_xlabel("environment steps")
    ax.set_ylabel(key.replace("_", " "))
    ax.set_title(title or "training curves (mean ± std over seeds)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".tmp.png")
    fig.savefig(tmp)
    plt.close(fig)
    tmp.replace(out)
    return out
