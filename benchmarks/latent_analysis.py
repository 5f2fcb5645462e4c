"""Latent-analysis benchmark: the ridge probe's cross-validation and the latent collection.

1. Ridge CV on ``N × T`` steps of ``H``-D synthetic latents (4 states), 7 alphas × 5 folds:
   :func:`copskin.analysis.probe.fit_probe` (per-fold sufficient statistics) against the
   baseline that refits every split explicitly (``ridge_fit`` on the split's steps), in the
   same process; both choose the same alpha (checked).
2. Collection on the ball-balancing task: :func:`~copskin.analysis.collect.collect_latents`
   of a freshly initialised paper-size GRU policy (256 units; one training iteration) against
   the baseline of stepping the same task with zero actions for the same number of steps.
   The ball is kept from falling (a level, unperturbed hand, a light ball at the centre, and
   the ball-fallen check disabled) so no chunk stops early.

Times are medians of ``--repeats`` on one torch thread; the machine is shared, so treat them
as rough and read the ratios.

    PYTHONPATH=. python benchmarks/latent_analysis.py [--n 1000 --t 100 --h 256] [--envs 100 --steps 100]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time

import numpy as np
import torch


def _median(fn, repeats):
    ts = []
    out = None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts), out


def bench_ridge(n, t, h, repeats):
    from copskin.analysis.latents import LatentSet
    from copskin.analysis.probe import DEFAULT_ALPHAS, fit_probe, r2_score, ridge_fit

    rng = np.random.default_rng(0)
    st = rng.standard_normal((n, t, 4))
    lat = np.concatenate([st + rng.standard_normal(st.shape), rng.standard_normal((n, t, h - 4))], -1)
    ds = LatentSet(lat, st, ("a", "b", "c", "d"), 0.05)

    def explicit():
        x, y = ds.latents.reshape(-1, h).astype(np.float64), ds.states.reshape(-1, 4)
        traj = np.repeat(np.arange(n), t)
        xs = (x - x.mean(0)) / (x.std(0) + 1e-8)
        order = np.random.default_rng(0).permutation(n)
        fold_of = np.empty(n, int)
        fold_of[order] = np.arange(n) % 5
        f = fold_of[traj]
        cv = {}
        for a in DEFAULT_ALPHAS:
            s = []
            for k in range(5):
                w, c = ridge_fit(xs[f != k], y[f != k], a)
                s.append(r2_score(xs[f == k] @ w + c, y[f == k]).mean())
            cv[a] = np.mean(s)
        return max(cv, key=cv.get)

    tb, a_base = _median(explicit, repeats)
    tf, probe = _median(lambda: fit_probe(ds), repeats)
    assert probe.alpha == a_base, (probe.alpha, a_base)
    print(f"ridge CV, {n} × {t} steps, H = {h}, 7 alphas × 5 folds")
    print(f"  explicit refits (baseline)   {tb:7.2f} s   1.00")
    print(f"  fit_probe (fold statistics)  {tf:7.2f} s   {tb / tf:5.1f}× faster   (same alpha {probe.alpha:g})")


def bench_collect(envs, steps, repeats):
    from copskin import tasks
    from copskin.analysis.collect import CollectConfig, collect_latents
    from copskin.rl.config import preset
    from copskin.rl.runner import train

    calm = {"ball_mass": [0.05, 0.05], "ball_offset_scale": 0.01, "hand_tilt": 0.0, "joint_offset": 0.0}
    with tempfile.TemporaryDirectory() as tmp:
        cfg = preset("cpu", task="balance", obs="cop", num_envs=8, iterations=1, save_interval=1,
                     num_steps_per_env=8, task_overrides=calm)
        run = train(cfg, out=tmp, console=False)["run_dir"]
        from copskin.tasks.balance import BalanceTask

        never = BalanceTask.ball_fallen
        BalanceTask.ball_fallen = lambda self: torch.zeros(self.num_envs, dtype=torch.bool)
        try:
            env = tasks.make("balance", num_envs=envs, obs="cop", seed=0, **calm)
            zero = torch.zeros(envs, 16)

            def bare():
                env.reset()
                for _ in range(steps):
                    env.step(zero)

            tb, _ = _median(bare, repeats)
            dt = env.control_dt
            cc = CollectConfig(trajectories=envs, seconds=steps * dt, batch=envs)
            tc, ds = _median(lambda: collect_latents(run, cc, console=False), repeats)
        finally:
            BalanceTask.ball_fallen = never
    assert int(ds.alive.sum()) == envs * steps
    print(f"collection, balance, {envs} environments × {steps} steps, GRU 256")
    print(f"  task steps, zero action (baseline)  {tb:6.2f} s   {envs * steps / tb:7.0f} env steps/s   1.00")
    print(f"  collect_latents                     {tc:6.2f} s   {envs * steps / tc:7.0f} env steps/s   "
          f"{tc / tb:4.2f}× the baseline's time")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--t", type=int, default=100)
    ap.add_argument("--h", type=int, default=256)
    ap.add_argument("--envs", type=int, default=100)
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    torch.set_num_threads(1)
    bench_ridge(args.n, args.t, args.h, args.repeats)
    bench_collect(args.envs, args.steps, args.repeats)


if __name__ == "__main__":
    main()
