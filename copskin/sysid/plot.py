"""The actuator figure: recorded versus simulated joint trajectories, before and after
identification, one column per probe type, one row per joint (as the paper's figure)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from copskin.robot.dynamics import HandDynamics
from copskin.robot.hand_data import JOINT_NAMES

from .recording import SysidRecording
from .replay import Replay

__all__ = ["plot_fit"]


def plot_fit(rec: SysidRecording, before: HandDynamics, after: HandDynamics, path, joints=None,
             hand_config: dict | None = None, title: str | None = None) -> Path:
    """Write the figure to ``path`` (PNG). ``joints``: rows (default the probed joints, at most 4).

    Each panel shows one probe segment of one joint: the commanded target, the recorded angle,
    the simulation with ``before`` (nominal) and ``after`` (identified) parameters, in degrees
    over the segment's time (s), and the RMS error of both simulations there (mrad).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    joints = list(joints or rec.probed_joints()[:4])
    kinds = [k for k in ("step", "ramp", "chirp") if any(s.kind == k for s in rec.segments)]
    if not joints or not kinds:
        raise ValueError("rec: expected probe segments (step / ramp / chirp) to plot")
    with Replay(rec, hand_config) as rp:
        sim = rp.simulate([before, after])
    fig, axes = plt.subplots(len(joints), len(kinds), figsize=(4.2 * len(kinds), 2.3 * len(joints) + 0.6),
                             squeeze=False)
    deg = 180.0 / np.pi
    for r, j in enumerate(joints):
        c = JOINT_NAMES.index(j)
        for k, kind in enumerate(kinds):
            ax = axes[r, k]
            seg = next((s for s in rec.segments if s.kind == kind and j in s.joints), None)
            if seg is None:
                ax.set_axis_off()
                continue
            rows = (rec.time >= seg.start) & (rec.time < seg.end)
            t = rec.time[rows] - seg.body_start
            ax.plot(t, rec.q_target[rows, c] * deg, color="0.6", lw=1.0, label="target")
            ax.plot(t, rec.q[rows, c] * deg, ".", color="k", ms=1.5, label="recorded")
            rms = []
            for i, (name, style) in enumerate((("before", dict(color="tab:red", ls="--")),
                                               ("after", dict(color="tab:blue")))):
                ax.plot(t, sim[i, rows, c] * deg, lw=1.2, label=f"sim {name}", **style)
                rms.append(1e3 * np.sqrt(np.nanmean((sim[i, rows, c] - rec.q[rows, c]) ** 2)))
            ax.set_title(f"{j} {kind}: RMS {rms[0]:.2f} → {rms[1]:.2f} mrad", fontsize=9)
            if k == 0:
                ax.set_ylabel("angle (deg)")
            if r == len(joints) - 1:
                ax.set_xlabel("time from probe start (s)")
            ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7, loc="best")
    fig.suptitle(title or "actuator identification: recorded vs simulated joint angles", fontsize=11)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
