"""Figures of a calibration: loss curve, per-taxel errors and confidence (PNG, matplotlib Agg)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

__all__ = ["plot_loss", "plot_taxel_errors"]


def _save(fig, path: Path) -> Path:
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp.png")
    fig.tight_layout()
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    os.replace(tmp, path)
    return path


def plot_loss(result, path) -> Path:
    """Torque RMS residual (N·m, log scale) per Adam step, with the nominal and final levels."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rms = np.sqrt(np.asarray(result.loss))
    fig, ax = plt.subplots(figsize=(6, 3.6))
    ax.semilogy(np.arange(len(rms)), rms * 1e3, label="fit (per step)")
    ax.axhline(result.rms_nominal * 1e3, color="C3", ls="--", lw=1, label=f"nominal rotations {result.rms_nominal * 1e3:.2f}")
    ax.axhline(result.rms_after * 1e3, color="C2", ls=":", lw=1, label=f"after fit {result.rms_after * 1e3:.2f}")
    steps = result.config.steps
    for r in range(1, result.config.rounds):
        ax.axvline(r * steps, color="0.7", lw=0.8)
    ax.set_xlabel("Adam step (grey: points re-estimated)")
    ax.set_ylabel("torque RMS residual (mN·m)")
    ax.set_title(f"orientation fit, {result.counts.get('contact', '?')} contact frames")
    ax.legend(fontsize=8)
    return _save(fig, path)


def plot_taxel_errors(result, path, true_rotations=None) -> Path:
    """Per taxel: predicted angular std (deg), and the error against the truth when given
    (before = nominal, after = fitted); flagged taxels marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .orientation import orientation_errors_deg

    n = len(result.angle_std_deg)
    x = np.arange(n)
    fig, ax = plt.subplots(figsize=(8, 3.6))
    if true_rotations is not None:
        e0 = orientation_errors_deg(result.nominal_rotations, true_rotations)
        e1 = orientation_errors_deg(result.rotations, true_rotations)
        ax.bar(x - 0.2, e0, 0.4, color="C3", alpha=0.6, label=f"nominal (median {np.median(e0):.2f}°)")
        ax.bar(x + 0.2, e1, 0.4, color="C2", label=f"fitted (median {np.median(e1):.2f}°)")
    std = np.asarray(result.angle_std_deg, dtype=np.float64)
    known = np.isfinite(std)  # a dead taxel's is infinite: nothing is known about it
    ax.plot(x[known], std[known], "k.", label="predicted std (°)")
    for i in result.flagged:
        ax.axvspan(i - 0.5, i + 0.5, color="orange", alpha=0.2)
    ax.set_xlabel("taxel (orange: flagged)" + ("; no std: dead, nominal" if not known.all() else ""))
    ax.set_ylabel("angle (deg)")
    ax.set_yscale("symlog", linthresh=1.0)
    ax.set_title("taxel orientation error against the hidden truth" if true_rotations is not None
                 else "taxel orientation confidence")
    ax.legend(fontsize=8)
    return _save(fig, path)
