"""Benchmark: environment steps per second of the insertion task against its bare physics.

For each ``num_envs`` the task is made with the ``cop`` representation, ``shape="all"`` and
MuJoCo on ``--nthread`` threads (torch on one). Two runners alternate on the *same* batch
(same model, per-simulation fields and held-peg states), ``--repeats`` times each:

* ``task``: ``env.step(zero actions)`` — action pipeline, 10 physics substeps, forward stages,
  contact sensing, rewards, resets, delays, noise and the observation;
* ``bare``: ``env.backend.batch.step(nstep=10)`` — the physics alone.

Printed: median environment steps per second of each and the task overhead
``t_task / t_bare − 1`` (median of back-to-back pairs). The machine is shared: quote medians
and ratios, not absolute numbers.

Usage: ``python benchmarks/insertion_step.py [--envs 64 256 1024] [--repeats 5] [--steps 5] [--nthread 2]``
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--envs", type=int, nargs="+", default=[64, 256, 1024])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--steps", type=int, default=5, help="control steps per timed block")
    ap.add_argument("--nthread", type=int, default=2)
    args = ap.parse_args()
    torch.set_num_threads(1)
    from copskin import tasks

    print(f"{'envs':>6} {'task steps/s':>13} {'bare steps/s':>13} {'overhead':>9}")
    for n in args.envs:
        env = tasks.make("insertion", n, "cop", 0, shape="all", nthread=args.nthread)
        zero = torch.zeros(n, 16)
        sub = env.cfg.substeps
        env.step(zero)
        t_task, t_bare, ratios = [], [], []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            for _ in range(args.steps):
                env.step(zero)
            a = time.perf_counter() - t0
            t0 = time.perf_counter()
            for _ in range(args.steps):
                env.backend.batch.step(nstep=sub)
            b = time.perf_counter() - t0
            t_task.append(a)
            t_bare.append(b)
            ratios.append(a / b - 1.0)
        rate = lambda ts: n * args.steps / statistics.median(ts)  # noqa: E731
        print(f"{n:>6} {rate(t_task):>13.0f} {rate(t_bare):>13.0f} {100 * statistics.median(ratios):>8.1f}%",
              flush=True)


if __name__ == "__main__":
    main()
