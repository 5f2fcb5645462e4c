"""The balancing stage of ``copskin demo``: a few seconds of ball balancing with zero actions.

Eight environments of ``balance`` (``cop`` observations, the paper's full randomization) run
``seconds`` of simulated time holding their reset pose. Printed: the observation sizes of
every representation, the mean of every reward term per step, how many balls fell and the
time to fall, and the fingertip forces the actor saw. A figure ``balance.png`` in ``out_dir``
shows the ball's path on the plate (plate frame) and the fingertips' CoP normal force of
environment 0 over time.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from copskin import tasks

__all__ = ["demo_stage"]


def demo_stage(out_dir: Path, console, seconds: float = 3.0, num_envs: int = 8, seed: int = 0) -> dict:
    """Run the stage; returns ``{"obs_dims", "reward_means", "falls", "time_to_fall_s",
    "mean_tip_force_N", "figure"}``."""
    import torch
    from rich.table import Table

    from copskin.tactile.representations import REPRESENTATIONS, obs_dim
    from copskin.tasks.observations import FINGERTIPS

    torch.set_num_threads(1)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    env = tasks.make("balance", num_envs=num_envs, obs="cop", seed=seed)
    steps = max(1, int(round(seconds / env.control_dt)))
    sums: dict[str, float] = {}
    path, force, falls, ttf = [], [], 0, []
    for _ in range(steps):
        _, _, dones, extras = env.step(torch.zeros(num_envs, 16))
        for k, v in extras["log"].items():
            if k.startswith("/reward/"):
                sums[k[8:]] = sums.get(k[8:], 0.0) + v / steps
        falls += int(extras["terminated"].sum())
        if "/episode/time_to_fall_s" in extras["log"] and bool(extras["terminated"].any()):
            ttf.append(extras["log"]["/episode/time_to_fall_s"])
        path.append(env.goal_offset()[0, :2].numpy().copy())
        force.append(env.contact.force[0].norm(dim=-1).numpy().copy())
    counts = [30, 30, 30, 30]
    dims = {r: 32 + obs_dim(r, counts) for r in REPRESENTATIONS}
    t1 = Table(title="balance: actor observation size per representation (+22 privileged for the critic)")
    for r in REPRESENTATIONS:
        t1.add_column(r, justify="right")
    t1.add_row(*[str(dims[r]) for r in REPRESENTATIONS])
    console.print(t1)
    t2 = Table(title=f"{num_envs} envs × {seconds:.0f} s, zero actions: reward terms (Table 6), mean per step")
    t2.add_column("term")
    t2.add_column("weighted mean", justify="right")
    for k, v in sums.items():
        t2.add_row(k, f"{v:+.3f}")
    console.print(t2)
    force = np.array(force)
    mean_tip = force.mean(0)
    ttf_mean = float(np.mean(ttf)) if ttf else float("nan")
    console.print(f"balls fallen: {falls} (mean time to fall {ttf_mean:.2f} s; the paper's proprioception-only "
                  f"policy on hardware: 1.38 s); diverged: {env.diverged_total}")
    console.print("mean CoP normal force seen on the fingertips (env 0): "
                  + ", ".join(f"{m} {f:.2f} N" for m, f in zip(FINGERTIPS, mean_tip)))
    fig_path = out_dir / "balance.png"
    _figure(np.array(path), force, env.control_dt, fig_path)
    return {"obs_dims": dims, "reward_means": sums, "falls": falls, "time_to_fall_s": ttf_mean,
            "mean_tip_force_N": mean_tip.tolist(), "figure": str(fig_path)}


def _figure(path: np.ndarray, force: np.ndarray, dt: float, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from copskin.tasks.observations import FINGERTIPS

    t = np.arange(len(path)) * dt
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    jumps = np.nonzero(np.linalg.norm(np.diff(path, axis=0), axis=1) > 0.02)[0] + 1  # episode restarts
    for seg in np.split(np.arange(len(path)), jumps):
        a.plot(100 * path[seg, 0], 100 * path[seg, 1], "-o", ms=2)
    a.add_patch(plt.Rectangle((-6, -6), 12, 12, fill=False, ls="--", color="gray"))
    a.set_aspect("equal")
    a.set_xlabel("ball x on the plate (cm)")
    a.set_ylabel("ball y on the plate (cm)")
    a.set_title("environment 0: ball path (restarts when it falls)")
    for k, m in enumerate(FINGERTIPS):
        b.plot(t, force[:, k], label=m)
    b.set_xlabel("time (s)")
    b.set_ylabel("CoP normal force (N)")
    b.set_title("fingertip touch (true, before delay and noise)")
    b.legend(fontsize=8)
    fig.tight_layout()
    tmp = out.with_name(out.name + ".tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    os.replace(tmp, out)
