"""Benchmark: environment steps per second of a task against its bare physics.

For each number of environments, the task (``copskin.tasks.make(task, n, obs="cop")``, all
randomization, noise, delays, auto-resets with their settle phase) runs control steps with
random actions on ``--nthread`` MuJoCo threads (torch on 1 thread). The baseline steps the
same compiled scene bare on a ``mujoco.batch.Batch`` of the same size and threads, from the
task's reset state (restored every ``--steps`` control steps, so the contacts are those of the
task), with joint targets from random actions through the same action pipeline (precomputed):
per control step one write of ``ctrl`` and ``batch.step(nstep=substeps)``, nothing else. Printed per size:
median env-steps/s of each over ``--repeats`` back-to-back pairs and the task overhead
``t_task / t_bare − 1`` (median over the pairs). The issue's aim: ≤ 25 %.

Usage: ``python benchmarks/task_step.py [--task balance] [--envs 64 256 1024] [--steps 20] [--repeats 3]``
"""

from __future__ import annotations

import argparse
import statistics
import time

import mujoco
import mujoco.batch
import numpy as np
import torch


def bare_runner(task, nthread: int, steps: int, seed: int = 0):
    b = mujoco.batch.Batch(task.model, task.num_envs, nthread)
    src = task.backend
    for name in ("qpos", "qvel", "ctrl"):
        b.bind(name)
    q0, v0, c0 = src.qpos.numpy().copy(), src.qvel.numpy().copy(), src.ctrl.numpy().copy()
    # the task's per-simulation model fields (masses, frictions, gains, hand tilt) too
    for name in ("body_mass", "body_inertia", "geom_friction", "actuator_gainprm", "actuator_biasprm", "body_quat"):
        vals = src.batch.expanded(name)
        if vals is not None:
            b.expand(name)[:] = vals
    b.set_const()
    substeps = task.cfg.substeps
    # the same kind of motion as the task's: random actions through the action pipeline,
    # precomputed (so the bare loop only writes ctrl and steps)
    from copskin.tasks.actions import apply_actions

    gen = torch.Generator().manual_seed(seed)
    q, inc = task.targets.clone(), torch.zeros_like(task.targets)
    targets = []
    for _ in range(steps):
        a = torch.rand(q.shape, generator=gen, dtype=torch.float64) * 2 - 1
        q, inc = apply_actions(a, q, inc, task.q_lower, task.q_upper, task.cfg.action.scale, task.cfg.action.alpha)
        targets.append(q.numpy().copy())
    act = task.act_ids.numpy()
    ctrl = b.bind("ctrl")

    def run() -> float:
        b.bind("qpos")[:] = q0
        b.bind("qvel")[:] = v0
        ctrl[:] = c0
        b.forward()
        t = time.perf_counter()
        for k in range(steps):
            ctrl[:, act] = targets[k]
            b.step(nstep=substeps)
        return time.perf_counter() - t

    return run


def task_runner(task, steps: int, gen: torch.Generator):
    def run() -> float:
        acts = [torch.rand(task.num_envs, task.num_actions, generator=gen) * 2 - 1 for _ in range(steps)]
        t = time.perf_counter()
        for a in acts:
            task.step(a)
        return time.perf_counter() - t

    return run


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--task", default="balance")
    ap.add_argument("--obs", default="cop")
    ap.add_argument("--envs", type=int, nargs="+", default=[64, 256, 1024])
    ap.add_argument("--steps", type=int, default=20, help="control steps per timed run")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--nthread", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    torch.set_num_threads(1)
    from copskin import tasks

    print(f"task {args.task}, obs {args.obs}, {args.nthread} MuJoCo threads, {args.steps} control steps per run, "
          f"{args.repeats} repeats (medians)")
    print(f"{'envs':>6} {'bare env-steps/s':>17} {'task env-steps/s':>17} {'overhead':>9}  resets/step")
    for n in args.envs:
        task = tasks.make(args.task, num_envs=n, obs=args.obs, seed=args.seed, nthread=args.nthread)
        gen = torch.Generator().manual_seed(args.seed)
        bare, run_task = bare_runner(task, args.nthread, args.steps), task_runner(task, args.steps, gen)
        run_task()  # warm-up: caches, first resets
        tb, tt, ratio = [], [], []
        for _ in range(args.repeats):
            b, t = bare(), run_task()
            tb.append(b)
            tt.append(t)
            ratio.append(t / b - 1.0)
        nsteps = n * args.steps
        # resets per control step: how often the task pays its reset (+ 0.1 s settle)
        resets = _count_resets(task)
        print(f"{n:>6} {nsteps / statistics.median(tb):>17.0f} {nsteps / statistics.median(tt):>17.0f} "
              f"{100 * statistics.median(ratio):>8.1f}%  {resets:.3f}")


def _count_resets(task, steps: int = 10) -> float:
    gen = torch.Generator().manual_seed(1)
    done = 0
    for _ in range(steps):
        _, _, d, _ = task.step(torch.rand(task.num_envs, task.num_actions, generator=gen) * 2 - 1)
        done += int(d.sum())
    return done / (steps * task.num_envs)


if __name__ == "__main__":
    np.set_printoptions(precision=3)
    main()
