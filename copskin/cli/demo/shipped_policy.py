"""The shipped cop balance policy in ``copskin demo``: the trained policy next to zero action.

The policy shipped in ``policies/balance/cop/`` (:mod:`copskin.rl.ship`; a run directory, so
:func:`copskin.rl.runner.load_policy` reads it) and a zero-action policy run the same seeded
episodes of an evaluation ball (the full Table 7 randomization, noise and delays, deterministic
policy) for up to ``seconds``. Printed: time-to-fall of both; the figure ``policy_balance.png``
shows the ball's distance from the plate centre over time, one line per episode, for both.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

import copskin

__all__ = ["demo_stage", "shipped_policy_dir", "compare_rollouts"]


def shipped_policy_dir(task: str = "balance", obs: str = "cop") -> Path | None:
    """``policies/<task>/<obs>`` of this source checkout, or None (an installed wheel has none)."""
    p = Path(copskin.__file__).resolve().parents[1] / "policies" / task / obs
    return p if (p / "run.yaml").is_file() else None


def compare_rollouts(run_dir, ball: str = "tennis", episodes: int = 8, seconds: float = 10.0, seed: int = 0) -> dict:
    """Distance of the ball from the plate centre ``(T, episodes)`` (m) and time-to-fall
    ``(episodes,)`` (s) of the policy in ``run_dir`` and of zero action, on the same seeds."""
    import torch

    from copskin.rl.checks import ZeroPolicy
    from copskin.rl.config import RunConfig

    from copskin.rl.runner import load_policy, make_env

    cfg = RunConfig.load(Path(run_dir) / "run.yaml")
    out = {}
    for name in ("policy", "zero"):
        env = make_env(cfg, seed_offset=31337 + seed, num_envs=episodes, ball=ball, eval_cap_s=seconds)
        policy = load_policy(run_dir, env=env)[3] if name == "policy" else ZeroPolicy(env.num_actions)
        obs = env.get_observations()
        steps = int(round(seconds / env.control_dt))
        alive = torch.ones(episodes, dtype=torch.bool)
        fall = torch.full((episodes,), float(seconds))
        dist = np.full((steps, episodes), np.nan)
        for k in range(steps):
            with torch.no_grad():
                a = policy(obs)
            obs, _, dones, extras = env.step(a)
            if hasattr(policy, "reset"):
                policy.reset(dones)
            ended = dones.bool() & alive
            keep = alive & ~ended  # an ended episode's environment already holds its next reset
            d = env.goal_offset()[:, :2].norm(dim=-1)
            dist[k, keep.numpy()] = d[keep].numpy()
            fall[ended & extras["terminated"]] = (k + 1) * env.control_dt
            alive &= ~dones.bool()
            if not bool(alive.any()):
                dist = dist[:k + 1]
                break
        out[name] = {"distance_m": dist, "time_to_fall_s": fall.numpy(), "dt": env.control_dt}
    return out


def demo_stage(out_dir: Path, console, ball: str = "tennis", episodes: int = 8, seconds: float = 10.0) -> dict:
    """Run the stage (module docstring); returns ``{"policy", "zero", "figure"}`` time-to-fall means."""
    import torch

    run = shipped_policy_dir()
    if run is None:
        console.print("no shipped policy in this install (policies/balance/cop/): stage skipped")
        return {"skipped": True}
    torch.set_num_threads(1)
    r = compare_rollouts(run, ball=ball, episodes=episodes, seconds=seconds)
    pol, zero = r["policy"]["time_to_fall_s"], r["zero"]["time_to_fall_s"]
    console.print(f"{ball} ball, {episodes} seeded episodes of up to {seconds:.0f} s, full randomization, noise "
                  f"and delays: shipped cop policy {pol.mean():.2f} ± {pol.std():.2f} s, zero action "
                  f"{zero.mean():.2f} ± {zero.std():.2f} s ({run})")
    fig = Path(out_dir) / "policy_balance.png"
    _figure(r, ball, fig)
    return {"policy": float(pol.mean()), "zero": float(zero.mean()), "figure": str(fig)}


def _figure(r: dict, ball: str, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.parent.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), sharey=True)
    for ax, (name, title) in zip(axes, (("policy", "shipped cop policy"), ("zero", "zero action"))):
        d, dt = r[name]["distance_m"], r[name]["dt"]
        t = np.arange(1, len(d) + 1) * dt
        ax.plot(t, 100 * d, lw=1)
        ax.axhline(2.4, ls="--", color="gray", lw=0.8)
        ax.set_title(f"{title}: time-to-fall {r[name]['time_to_fall_s'].mean():.1f} s")
        ax.set_xlabel("time (s)")
    axes[0].set_ylabel(f"{ball} ball: distance from the plate centre (cm)")
    axes[0].text(0.02, 2.6, "support triangle (inradius)", fontsize=7, color="gray")
    fig.tight_layout()
    tmp = out.with_name(out.name + ".tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    os.replace(tmp, out)
