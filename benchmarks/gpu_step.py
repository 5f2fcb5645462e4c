"""Benchmark: env steps/s of MuJoCo Warp (``backend="warp"``) against the CPU backend
(``mujoco.batch``) on the same machine, physics alone and the whole environment step.

For each number of worlds ``n`` the task is built twice with the same seed
(``tasks.make(task, n, obs, seed)``: all randomization, noise, delays, auto-resets), on
``backend="batch"`` (``--nthread`` MuJoCo threads, default all cores) and on ``backend="warp"``
(``--device``, default the first GPU). Two measurements, each the median of ``--repeats``:

* **physics**: from the task's reset state, ``--steps`` control steps of joint targets from
  random actions through the task's action pipeline (precomputed, on the backend's device):
  per step one ``ctrl`` write and ``step(substeps)`` (forward stages at the new state, the
  divergence mask), nothing else. Warp: :class:`~copskin.sim.warp_backend.WarpBackend`
  itself (CUDA graph, no host copies; timed to a device synchronize).
* **env step**: ``task.step(random actions)`` — actions, physics, CoP, observation pipeline,
  rewards, resets (with their settle). On warp this includes the host mirror's copies of the
  state and the outputs the task reads (measured: MB per control step, both ways).

Printed per ``n``: env steps/s of warp and batch and the ratio warp / batch. The issue's aim on
one H100-class GPU for balance: ≥ 100k env steps/s and ≥ 30× the CPU backend.

Usage (GPU): ``python benchmarks/gpu_step.py [--envs 1024 4096 16384] [--steps 20] [--repeats 3]``
On a CPU-only machine (Warp's CPU device; minutes per row): ``--device cpu --envs 4 --steps 2``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np
import torch


def _sync(dev) -> None:
    if dev.type == "cuda":
        torch.cuda.synchronize(dev)


def physics_runner(task, be, steps: int, seed: int = 0):
    """Times ``steps`` control steps of bare physics on backend ``be`` (BatchBackend or
    WarpBackend) from ``task``'s current state; returns seconds."""
    from copskin.tasks.actions import apply_actions

    dev = be.qpos.device
    gen = torch.Generator().manual_seed(seed)
    q, inc = task.targets.clone(), torch.zeros_like(task.targets)
    targets = []
    for _ in range(steps):
        a = torch.rand(q.shape, generator=gen, dtype=torch.float64) * 2 - 1
        q, inc = apply_actions(a, q, inc, task.q_lower, task.q_upper, task.cfg.action.scale, task.cfg.action.alpha)
        targets.append(q.to(device=dev, dtype=be.ctrl.dtype))
    q0, v0, c0 = be.qpos.clone(), be.qvel.clone(), be.ctrl.clone()
    act = task.act_ids.to(dev)
    substeps = task.cfg.substeps

    def run() -> float:
        be.qpos.copy_(q0)
        be.qvel.copy_(v0)
        be.ctrl.copy_(c0)
        be.forward()
        _sync(dev)
        t = time.perf_counter()
        for k in range(steps):
            be.ctrl[:, act] = targets[k]
            be.step(substeps)
        _sync(dev)
        return time.perf_counter() - t

    return run


def task_runner(task, steps: int, seed: int = 0):
    gen = torch.Generator().manual_seed(seed)

    def run() -> float:
        acts = [torch.rand(task.num_envs, task.num_actions, generator=gen) * 2 - 1 for _ in range(steps)]
        t = time.perf_counter()
        for a in acts:
            task.step(a)
        return time.perf_counter() - t

    return run


def median_rate(run, n: int, steps: int, repeats: int) -> float:
    run()  # warm-up: kernels, graph capture, caches
    return n * steps / statistics.median(run() for _ in range(repeats))


def copied_mb_per_step(task, steps: int, seed: int = 0) -> float:
    """Host↔device MB (both ways) the mirror copied per control step over ``steps`` steps."""
    b = task.backend
    b0 = b.bytes_h2d + b.bytes_d2h
    task_runner(task, steps, seed)()
    return (b.bytes_h2d + b.bytes_d2h - b0) / steps / 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--task", default="balance")
    ap.add_argument("--obs", default="cop")
    ap.add_argument("--envs", type=int, nargs="+", default=None,
                    help="worlds per row (default 1024 2048 4096 8192 16384; on --device cpu: 4)")
    ap.add_argument("--steps", type=int, default=20, help="control steps per timed run")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--device", default="cuda", help="Warp device: cuda, cuda:K or cpu (slow, for trying it)")
    ap.add_argument("--nthread", type=int, default=os.cpu_count(), help="MuJoCo threads of the CPU backend")
    ap.add_argument("--cpu-max-envs", type=int, default=None,
                    help="skip the CPU backend above this many worlds (its time grows linearly)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    envs = args.envs or ([4] if args.device == "cpu" else [1024, 2048, 4096, 8192, 16384])
    torch.set_num_threads(1)
    from copskin import tasks
    from copskin.sim.warp_backend import require_warp

    wp, mjw = require_warp()
    card = torch.cuda.get_device_name(torch.device(args.device)) if args.device.startswith("cuda") else "Warp CPU device"
    print(f"task {args.task}, obs {args.obs}; warp on {args.device} ({card}), mujoco_warp {mjw.__version__}, "
          f"warp {wp.__version__}; batch on {args.nthread} MuJoCo threads; {args.steps} control steps per run, "
          f"{args.repeats} repeats (medians), env steps/s")
    print(f"{'worlds':>7} | {'physics warp':>12} {'batch':>10} {'ratio':>6} | {'env step warp':>13} {'batch':>10} "
          f"{'ratio':>6} | mirror MB/step")
    for n in envs:
        tw = tasks.make(args.task, num_envs=n, obs=args.obs, seed=args.seed, backend="warp", warp_device=args.device)
        pw = median_rate(physics_runner(tw, tw.backend.dev, args.steps, args.seed), n, args.steps, args.repeats)
        ew = median_rate(task_runner(tw, args.steps, args.seed), n, args.steps, args.repeats)
        mb = copied_mb_per_step(tw, args.steps, args.seed)
        del tw
        if args.cpu_max_envs is None or n <= args.cpu_max_envs:
            tb = tasks.make(args.task, num_envs=n, obs=args.obs, seed=args.seed, nthread=args.nthread)
            pb = median_rate(physics_runner(tb, tb.backend, args.steps, args.seed), n, args.steps, args.repeats)
            eb = median_rate(task_runner(tb, args.steps, args.seed), n, args.steps, args.repeats)
            del tb
            cpu = f"{pb:>10.0f} {pw / pb:>6.2f} | {ew:>13.0f} {eb:>10.0f} {ew / eb:>6.2f}"
        else:
            cpu = f"{'-':>10} {'-':>6} | {ew:>13.0f} {'-':>10} {'-':>6}"
        print(f"{n:>7} | {pw:>12.0f} {cpu} | {mb:.2f}", flush=True)


if __name__ == "__main__":
    np.set_printoptions(precision=3)
    main()
