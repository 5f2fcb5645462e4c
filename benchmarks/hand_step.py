"""Benchmark: mj_step throughput of the simulated hand, without and with the 18 contact sensors.

Scenes: ``hand`` (the hand alone, held at a pose, no contacts) and ``hand+ball`` (palm up, a
50 g ball of radius 25 mm resting on the palm pads, so the sensors have contacts to reduce).
Each is built twice from the same spec options: without contact sensors (``modules=()``) and
with all 18. Runners: one Python loop of ``mujoco.mj_step`` over ``nsim`` MjData (the
baseline), and ``mujoco.batch.Batch(model, nsim, nthread=2).step(nstep=k)`` for several
``nsim``. Printed: median simulation steps per second over repeats, the batch speed-up over
the MjData loop, and the sensors' overhead ``(t_with / t_without − 1)`` as the median over back-to-back pairs, and
from the fastest run of each ("best-of", the least disturbed by other load on the machine).

Usage: ``python benchmarks/hand_step.py [--repeats 21] [--nsim 64 256 1024] [--steps 10000] [--scaling]``
"""

from __future__ import annotations

import argparse
import statistics
import time

import mujoco
import mujoco.batch
import numpy as np

from copskin.robot.allegro import build, compile_model
from copskin.robot.hand_data import JOINT_NAMES
from copskin.sim.probe import HOLD_POSE

PALM_UP = (0.7071067811865476, 0.0, -0.7071067811865476, 0.0)  # palm normal (+x) to world +z


def make_model(scene: str, sensors: bool):
    spec = build(modules=None if sensors else (), taxel_sites=False,
                 base_quat=PALM_UP if scene == "hand+ball" else (1, 0, 0, 0))
    if scene == "hand+ball":
        # ball resting on palm_1's pad: pad top is at palm x = 0.019 → world z = 0.019 (palm up)
        site_pos_palm = np.array([0.019, -0.021, -0.0204])
        world = np.array([site_pos_palm[2] * -1.0, site_pos_palm[1], site_pos_palm[0]])  # Ry(-90)
        ball = spec.worldbody.add_body(name="ball", pos=(world + [0, 0, 0.025 - 0.0003]).tolist())
        ball.add_freejoint()
        ball.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.025, 0, 0], mass=0.05)
    return compile_model(spec)


def initial_state(model):
    data = mujoco.MjData(model)
    for j, q in zip(JOINT_NAMES, HOLD_POSE):
        data.qpos[model.jnt_qposadr[model.joint(j).id]] = q
        data.ctrl[model.actuator(j).id] = q
    mujoco.mj_forward(model, data)
    return data


def prepare_loop(model, nsim: int, total: int):
    """A callable timing a Python loop of mj_step over ``nsim`` MjData; returns steps/s."""
    d0 = initial_state(model)
    datas = [mujoco.MjData(model) for _ in range(nsim)]
    nstep = max(1, total // nsim)

    def run() -> float:
        for d in datas:
            mujoco.mj_copyData(d, model, d0)
        t = time.perf_counter()
        for _ in range(nstep):
            for d in datas:
                mujoco.mj_step(model, d)
        return nstep * nsim / (time.perf_counter() - t)

    return run


def prepare_batch(model, nsim: int, total: int, nthread: int = 2):
    """A callable timing ``Batch.step(nstep)`` over ``nsim`` simulations; returns steps/s."""
    d0 = initial_state(model)
    b = mujoco.batch.Batch(model, nsim, nthread)
    b.bind("sensordata")
    qpos, qvel, ctrl = b.bind("qpos"), b.bind("qvel"), b.bind("ctrl")
    nstep = max(1, total // nsim)

    def run() -> float:
        b.reset()
        qpos[:] = d0.qpos
        qvel[:] = 0.0
        ctrl[:] = d0.ctrl
        b.forward()
        t = time.perf_counter()
        b.step(nstep=nstep)
        return nstep * nsim / (time.perf_counter() - t)

    return run


def best_single(models: dict, reps: int = 15, nstep: int = 3000) -> dict:
    """Best-of-``reps`` µs per mj_step on one MjData (one thread), alternating the models: the
    figure least disturbed by other load on the machine."""
    datas = {k: initial_state(m) for k, m in models.items()}
    best = {k: float("inf") for k in models}
    for _ in range(reps):
        for k, m in models.items():
            d = datas[k]
            t = time.perf_counter()
            for _ in range(nstep):
                mujoco.mj_step(m, d)
            best[k] = min(best[k], (time.perf_counter() - t) / nstep * 1e6)
    return best


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=21)
    ap.add_argument("--nsim", type=int, nargs="+", default=[64, 256, 1024])
    ap.add_argument("--steps", type=int, default=10000, help="simulation steps per measurement")
    ap.add_argument("--loop-nsim", type=int, default=64, help="MjData in the baseline loop")
    ap.add_argument("--scaling", action="store_true",
                    help="only: best-of µs/step of the hand with 0, 1, 6 and 18 contact sensors")
    args = ap.parse_args(argv)
    if args.scaling:
        from copskin.robot.allegro import module_names

        models = {n: compile_model(build(modules=module_names()[:n], taxel_sites=False)) for n in (0, 1, 6, 18)}
        b = best_single(models, reps=21)
        print("hand alone, one MjData, best of 21 x 3000 steps (µs/step): "
              + ", ".join(f"{n} sensors {v:.2f}" for n, v in b.items())
              + f"; 18 vs 0: {100 * (b[18] / b[0] - 1):.1f}%")
        return 0
    print(f"mujoco {mujoco.__version__}; {args.repeats} repeats, {args.steps} steps per measurement; "
          f"medians in simulation steps per second")
    print(f"{'scene':<10} {'runner':<22} {'no sensors':>11} {'18 sensors':>11} {'overhead':>9} {'best-of':>8} "
          f"{'vs loop':>8}")
    for scene in ("hand", "hand+ball"):
        models = {s: make_model(scene, s) for s in (False, True)}
        ncon = initial_state(models[True]).ncon
        runners = [(f"MjData loop x{args.loop_nsim}", lambda m: prepare_loop(m, args.loop_nsim, args.steps // 2))]
        runners += [(f"batch nsim={n} 2 thr", (lambda n: lambda m: prepare_batch(m, n, args.steps))(n))
                    for n in args.nsim]
        base = None
        for name, prep in runners:
            fns = {s: prep(models[s]) for s in (False, True)}
            rate = {False: [], True: []}
            ratio = []
            for _ in range(args.repeats):  # back to back, so that drift in CPU load cancels
                a = fns[False]()
                b = fns[True]()
                rate[False].append(a)
                rate[True].append(b)
                ratio.append(a / b - 1.0)
            r0, r1 = statistics.median(rate[False]), statistics.median(rate[True])
            if base is None:
                base = r1
            best = max(rate[False]) / max(rate[True]) - 1.0  # fastest runs: least disturbed by load
            print(f"{scene:<10} {name:<22} {r0:>11.0f} {r1:>11.0f} {100 * statistics.median(ratio):>8.1f}% "
                  f"{100 * best:>7.1f}% {r1 / base:>7.2f}x")
        print(f"{'':<10} (contacts at the start: {ncon})")
        b = best_single(models)
        print(f"{scene:<10} one MjData, best of 15: {b[False]:.2f} µs/step without sensors, {b[True]:.2f} with: "
              f"overhead {100 * (b[True] / b[False] - 1):.1f}%")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
