"""Benchmark: the insertion scene's physics, the default collision scene against the old one.

Two insertion tasks (``cop``, ``shape="all"``, the same seed) are built in one process: the
default (``collide="grasp"``: the unused shapes parked at the body level, no hand–table/hole
pairs; :mod:`copskin.tasks.insertion_scene`) and the old scene (``--old``, default
``collide=all``; any ``KEY=VALUE`` task overrides, as ``--set`` takes them).

1. Profile: each scene's own states, one simulation per shape — ``held``: ``--profile-steps``
   substeps from the reset with zero action, then as many with the joint targets shaken by
   ±0.15 rad every control period; ``descent``: every control step of the scripted descent
   (``hand_lift=True``, aligned pegs, 3 s at 1 cm/s: the heads enter their holes) — are
   replayed one ``mj_step`` at a time on one ``MjData`` per shape, with MuJoCo's stage timers
   read through a C clock (``omp_get_wtime``: no Python in the timed path); each state is
   stepped 3 times per scene, alternating, and the fastest kept. Printed: µs per substep of
   each stage, contacts and solver iterations per substep.
2. Throughput: ``--envs`` environments on ``--nthread`` MuJoCo threads, ``--repeats``
   alternating runs of ``--steps`` control steps per scene and workload, medians:

   * ``held``: the bare physics (``batch.step(nstep=substeps)``) from the reset state, zero action;
   * ``descent``: the bare physics of the scripted descent (``hand_lift=True``, aligned pegs,
     :mod:`copskin.tasks.insertion_script`) from the moment the heads reach the rim (after
     1.5 s at 1 cm/s), the lift's set point lowered 0.5 mm per control step: the heads enter
     their holes (the hand's table/hole pairs stay on with the lift: only the parking counts);
   * ``env.step (zero)`` and ``env.step (random)``: the whole task step (actions U(−1, 1)).

   Printed: env-steps/s of each and the old/new time ratio (median of the paired runs).

Usage: ``python benchmarks/insertion_physics.py [--envs 128] [--steps 10] [--repeats 5]
[--nthread 1] [--old collide=all]``
"""

from __future__ import annotations

import argparse
import ctypes
import statistics
import time

import mujoco
import numpy as np
import torch

STAGES = ("STEP", "POS_KINEMATICS", "POS_INERTIA", "POS_COLLISION", "COL_BROAD", "COL_NARROW", "POS_MAKE",
          "POS_PROJECT", "VELOCITY", "ACTUATION", "CONSTRAINT", "ADVANCE")


def c_clock():
    """A C function returning seconds (libgomp's ``omp_get_wtime``) for ``mjcb_time``: MuJoCo
    calls it around every stage, so a Python clock would time itself."""
    f = ctypes.CDLL("libgomp.so.1").omp_get_wtime
    f.restype = ctypes.c_double
    return f


def parse_pairs(items) -> dict:
    import yaml

    out = {}
    for kv in items:
        if "=" not in kv:
            raise SystemExit(f"--old {kv!r}: expected KEY=VALUE")
        k, v = kv.split("=", 1)
        out[k.strip()] = yaml.safe_load(v)
    return out


def record_states(env, steps: int, seed: int = 0):
    """Per simulation of ``env`` (one per shape), ``steps`` substeps held with zero action and
    ``steps`` more with the targets shaken every control period: ``[(sim, state), ...]``."""
    b = env.backend.batch
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    rng = np.random.default_rng(seed)
    out = []
    for i in range(env.num_envs):
        m, d = b.get_model(i), b.get_data(i)
        mujoco.mj_forward(m, d)
        ctrl0 = d.ctrl.copy()
        for t in range(2 * steps):
            if t >= steps and t % env.cfg.substeps == 0:
                d.ctrl[:] = ctrl0 + rng.uniform(-0.15, 0.15, size=d.ctrl.shape)
            mujoco.mj_step(m, d)
            s = np.zeros(mujoco.mj_stateSize(m, spec))
            mujoco.mj_getState(m, d, s, spec)
            out.append((i, s))
    return out


def record_descent(env, seconds: float = 3.0):
    """States of every simulation of ``env`` (``hand_lift=True``) at every control step of the
    scripted descent (:func:`~copskin.tasks.insertion_script.run_scripted`, 1 cm/s)."""
    from copskin.tasks.insertion_script import run_scripted

    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    out = []

    def on_step(e, t):
        for i in range(e.num_envs):
            s = np.zeros(mujoco.mj_stateSize(e.model, spec))
            mujoco.mj_getState(e.model, e.backend.batch.get_data(i), s, spec)
            out.append((i, s))

    run_scripted(env, seconds=seconds, speed=0.01, on_step=on_step)
    return out


def profile(runs: dict, reps: int = 3) -> dict:
    """Stage timers (µs per substep), contacts and solver iterations: ``runs`` maps a name to
    ``(env, states)``, each state replayed on its simulation's model (module docstring)."""
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    T = mujoco.mjtTimer
    idx = [int(getattr(T, f"mjTIMER_{s}")) for s in STAGES]
    for k, (env, states) in list(runs.items()):
        b = env.backend.batch
        models = [b.get_model(i) for i in range(env.num_envs)]
        runs[k] = (models, [mujoco.MjData(m) for m in models], states)
    mujoco.set_mjcb_time(c_clock())
    try:
        res = {}
        for k, (models, datas, states) in runs.items():
            res[k] = {"t": np.zeros(len(STAGES)), "ncon": 0.0, "niter": 0.0, "n": len(states)}
        n = max(len(r[2]) for r in runs.values())
        for j in range(n):
            for k, (models, datas, states) in runs.items():
                if j >= len(states):
                    continue
                i, s = states[j]
                best = None
                for _ in range(reps):
                    m, d = models[i], datas[i]
                    mujoco.mj_setState(m, d, s, spec)
                    for t in idx:
                        d.timer[t].duration = 0.0
                    mujoco.mj_step(m, d)
                    v = np.array([d.timer[t].duration for t in idx])
                    best = v if best is None else np.minimum(best, v)
                res[k]["t"] += best
                res[k]["ncon"] += d.ncon
                res[k]["niter"] += d.solver_niter[0]
    finally:
        mujoco.set_mjcb_time(None)
    for r in res.values():
        r["t"] *= 1e6 / r["n"]
        r["ncon"] /= r["n"]
        r["niter"] /= r["n"]
    return res


def runners(n: int, nthread: int, steps: int, overrides: dict, seed: int = 0, pre_s: float = 1.5):
    """The timed workloads (module docstring) of one scene, as functions returning seconds."""
    from copskin import tasks
    from copskin.tasks.insertion_script import run_scripted

    env = tasks.make("insertion", n, "cop", seed, shape="all", nthread=nthread, **overrides)
    lift = tasks.make("insertion", n, "cop", seed, shape="all", nthread=nthread, hand_lift=True, randomize=False,
                      peg_yaw=(0.0, 0.0), **overrides)
    sub = env.cfg.substeps

    def bare(backend, ctrl_step=None):
        q0, v0, c0 = backend.qpos.clone(), backend.qvel.clone(), backend.ctrl.clone()

        def run() -> float:
            backend.qpos[:] = q0
            backend.qvel[:] = v0
            backend.ctrl[:] = c0
            backend.batch.forward()
            t = time.perf_counter()
            for _ in range(steps):
                if ctrl_step is not None:
                    ctrl_step()
                backend.batch.step(nstep=sub)
            return time.perf_counter() - t

        return run

    held = bare(env.backend)
    # the scripted descent's physics from the moment the head reaches the rim (pre_s at 1 cm/s)
    run_scripted(lift, seconds=pre_s, speed=0.01)
    act = lift.lift[1]

    def lower() -> None:
        lift.backend.ctrl[:, act] -= 0.01 * lift.control_dt

    descent = bare(lift.backend, lower)
    zero = torch.zeros(n, 16)
    gen = torch.Generator().manual_seed(seed)
    acts = [torch.rand(n, 16, generator=gen) * 2 - 1 for _ in range(steps)]

    def step_zero() -> float:
        env.reset()
        t = time.perf_counter()
        for _ in range(steps):
            env.step(zero)
        return time.perf_counter() - t

    def step_random() -> float:
        env.reset()
        t = time.perf_counter()
        for a in acts:
            env.step(a)
        return time.perf_counter() - t

    return env, {"held": held, "descent": descent, "env.step (zero)": step_zero, "env.step (random)": step_random}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--envs", type=int, default=128)
    p.add_argument("--steps", type=int, default=10, help="control steps per timed run")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--nthread", type=int, default=1)
    p.add_argument("--profile-steps", type=int, default=60, help="substeps per shape and phase in the profile")
    p.add_argument("--old", action="append", default=None, metavar="KEY=VALUE",
                   help="overrides that restore the old scene (default: collide=all)")
    a = p.parse_args(argv)
    torch.set_num_threads(1)
    old = parse_pairs(a.old or ["collide=all"])
    from copskin import tasks

    # 1. profile, one MjData per shape: held/shaken (fixed palm) and the scripted descent (lift)
    runs = {}
    for k, over in (("new", {}), ("old", old)):
        env = tasks.make("insertion", 6, "cop", 0, shape="all", nthread=1, **over)
        runs[f"held {k}"] = (env, record_states(env, a.profile_steps))
        lift = tasks.make("insertion", 6, "cop", 0, shape="all", nthread=1, hand_lift=True, randomize=False,
                          peg_yaw=(0.0, 0.0), **over)
        runs[f"descent {k}"] = (lift, record_descent(lift))
    prof = profile(runs)
    print(f"profile: mj_step per substep (µs, fastest of 3 per state), old = {old}; held: "
          f"{prof['held new']['n']} held/shaken states, descent: {prof['descent new']['n']} states of the "
          "scripted descent (6 shapes)")
    print("| stage | held old | held new | new / old | descent old | descent new | new / old |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for j, s in enumerate(STAGES):
        row = []
        for ph in ("held", "descent"):
            o, w = prof[f"{ph} old"]["t"][j], prof[f"{ph} new"]["t"][j]
            row += [f"{o:.2f}", f"{w:.2f}", f"{w / o if o else float('nan'):.2f}"]
        print(f"| {s.lower()} | " + " | ".join(row) + " |")
    for key in ("ncon", "niter"):
        row = [f"{prof[f'{ph} {k}'][key]:.2f}" for ph in ("held", "descent") for k in ("old", "new")]
        print(f"| {key} / substep | {row[0]} | {row[1]} | | {row[2]} | {row[3]} | |")

    # 2. throughput, alternating
    n = a.envs
    env_new, run_new = runners(n, a.nthread, a.steps, {})
    env_old, run_old = runners(n, a.nthread, a.steps, old)
    times = {(s, w): [] for w in run_new for s in ("old", "new")}
    for w in run_new:  # warm-up
        run_old[w]()
        run_new[w]()
    for _ in range(a.repeats):
        for w in run_new:
            times[("old", w)].append(run_old[w]())
            times[("new", w)].append(run_new[w]())
    print(f"\n{n} envs, {a.steps} control steps of {env_new.control_dt:g} s, {a.nthread} MuJoCo thread(s), "
          f"medians of {a.repeats} alternating runs")
    print("| workload | old env-steps/s | new env-steps/s | old / new time |")
    print("|---|---:|---:|---:|")
    for w in run_new:
        to, tn = times[("old", w)], times[("new", w)]
        ratio = statistics.median([x / y for x, y in zip(to, tn)])
        print(f"| {w} | {n * a.steps / statistics.median(to):,.0f} | {n * a.steps / statistics.median(tn):,.0f} "
              f"| {ratio:.3f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
