"""Benchmark: the balance scene's physics against a primitive hand + plate + ball of the same step.

Three scenes, each stepped bare on a ``mujoco.batch.Batch`` of ``--envs`` simulations (one
``ctrl`` write and ``step(nstep=substeps)`` per control step, small random joint targets about
the support pose; the plate and ball state restored every ``--steps`` control steps so the
contacts stay those of a balancing episode):

* ``primitive`` — 16 hinge joints (four fingers of four capsule links on a fixed palm box),
  PD position actuators, a 12 cm plate resting on the four distal capsules and a ball on it:
  the least a 16-joint hand balancing a plate can cost;
* ``task (old)`` — the balance task's model as before this change (5 ms × 10 substeps, the 368
  taxel sites, every hand geom colliding);
* ``task`` — the balance task's model as it is now (10 ms × 5, no taxel sites, fingertips only).

Printed per scene: median control steps/s × envs over ``--repeats`` alternating runs and the
ratio of each task model's time to the primitive's (the issue's aim: ≤ 1.5× for the new one).
The full environment step (``env.step``, observations and rewards included) is timed too.

Usage: ``python benchmarks/balance_physics.py [--envs 128] [--steps 40] [--repeats 5] [--nthread 1]``
"""

from __future__ import annotations

import argparse
import statistics
import time

import mujoco
import mujoco.batch
import numpy as np
import torch


def primitive_model(timestep: float) -> mujoco.MjModel:
    """Palm box, four fingers of four capsule links (hinges, PD actuators kp 6 kv 0.15), a
    plate on the four tips, a ball on the plate."""
    s = mujoco.MjSpec()
    s.option.timestep = timestep
    s.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    s.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    s.option.impratio = 10.0
    wb = s.worldbody
    wb.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0.5, 0.5, 0.01])
    palm = wb.add_body(name="palm", pos=[0, 0, 0.25])
    palm.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.05, 0.05, 0.01], contype=0, conaffinity=0)
    corners = [(0.035, 0.035), (0.035, -0.035), (-0.035, 0.035), (-0.035, -0.035)]
    L = 0.025
    for f, (x, y) in enumerate(corners):
        parent, pos = palm, [x, y, 0.01]
        for k in range(4):
            b = parent.add_body(pos=pos)
            b.add_joint(name=f"j{f}{k}", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 1, 0], range=[-0.5, 0.5],
                        damping=0.05, armature=0.002)
            last = k == 3
            b.add_geom(type=mujoco.mjtGeom.mjGEOM_CAPSULE, fromto=[0, 0, 0, 0, 0, L], size=[0.01, 0, 0], mass=0.02,
                       contype=1 if last else 0, conaffinity=1 if last else 0, friction=[1.85, 0.005, 0.0001])
            a = s.add_actuator(name=f"a{f}{k}", target=f"j{f}{k}", trntype=mujoco.mjtTrn.mjTRN_JOINT)
            a.gainprm[0] = 6.0
            a.biastype = mujoco.mjtBias.mjBIAS_AFFINE
            a.biasprm[:3] = [0.0, -6.0, -0.15]
            parent, pos = b, [0, 0, L]
    top = 0.25 + 0.01 + 4 * L + 0.01
    plate = wb.add_body(name="plate", pos=[0, 0, top + 0.0025])
    plate.add_freejoint()
    plate.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.06, 0.06, 0.0025], mass=0.045, friction=[0.005, 0.005, 0.0001])
    ball = wb.add_body(name="ball", pos=[0.005, 0.0, top + 0.005 + 0.033])
    ball.add_freejoint()
    ball.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.033, 0, 0], mass=0.15, friction=[0.005, 0.005, 0.0])
    return s.compile()


def runner(model, n: int, nthread: int, steps: int, substeps: int, q_ctrl0: np.ndarray, seed: int = 0):
    """A timed bare loop on ``n`` copies of ``model`` (module docstring); ``q_ctrl0`` the targets."""
    b = mujoco.batch.Batch(model, n, nthread)
    qpos, qvel, ctrl = b.bind("qpos"), b.bind("qvel"), b.bind("ctrl")
    d = mujoco.MjData(model)
    d.ctrl[:] = q_ctrl0
    jids = [model.actuator_trnid[i, 0] for i in range(model.nu)]
    for i, j in enumerate(jids):
        d.qpos[model.jnt_qposadr[j]] = q_ctrl0[i]
    mujoco.mj_forward(model, d)
    for _ in range(int(0.3 / model.opt.timestep)):  # let the plate and ball settle
        mujoco.mj_step(model, d)
    d.qvel[:] = 0
    q0, v0 = np.tile(d.qpos, (n, 1)), np.tile(d.qvel, (n, 1))
    rng = np.random.default_rng(seed)
    targets = [q_ctrl0 + rng.uniform(-0.01, 0.01, (n, model.nu)) for _ in range(steps)]

    def run() -> float:
        qpos[:] = q0
        qvel[:] = v0
        b.forward()
        t = time.perf_counter()
        for tg in targets:
            ctrl[:] = tg
            b.step(nstep=substeps)
        return time.perf_counter() - t

    return run


def task_runner(n: int, nthread: int, steps: int, **overrides):
    from copskin import tasks

    env = tasks.make("balance", num_envs=n, obs="cop", seed=0, nthread=nthread, **overrides)
    q = np.zeros(env.model.nu)
    q[env.act_ids.numpy()] = env.q_support.numpy()
    bare = runner(env.model, n, nthread, steps, env.cfg.substeps, q)
    gen = torch.Generator().manual_seed(0)
    acts = [0.2 * torch.randn(n, 16, generator=gen) for _ in range(steps)]

    def full() -> float:
        env.reset()
        t = time.perf_counter()
        for a in acts:
            env.step(a)
        return time.perf_counter() - t

    return env, bare, full


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--envs", type=int, default=128)
    p.add_argument("--steps", type=int, default=40)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--nthread", type=int, default=1)
    a = p.parse_args(argv)
    torch.set_num_threads(1)
    n = a.envs
    env_new, bare_new, full_new = task_runner(n, a.nthread, a.steps)
    env_old, bare_old, full_old = task_runner(n, a.nthread, a.steps, timestep=0.005, substeps=10, taxel_sites=True,
                                              collide="all")
    prim = primitive_model(env_new.cfg.timestep)
    bare_prim = runner(prim, n, a.nthread, a.steps, env_new.cfg.substeps, np.zeros(prim.nu))
    runs = {"primitive": bare_prim, "task (old)": bare_old, "task": bare_new,
            "env.step (old)": full_old, "env.step": full_new}
    times = {k: [] for k in runs}
    for k, f in runs.items():  # warm-up
        f()
    for _ in range(a.repeats):
        for k, f in runs.items():
            times[k].append(f())
    print(f"{n} envs, {a.steps} control steps of 0.05 s, {a.nthread} MuJoCo thread(s), medians of {a.repeats}")
    print("| scene | env-steps/s | time / primitive |")
    print("|---|---:|---:|")
    tp = statistics.median(times["primitive"])
    for k, ts in times.items():
        t = statistics.median(ts)
        print(f"| {k} | {n * a.steps / t:,.0f} | {t / tp:.2f} |")
    ratios = [o / nw for o, nw in zip(times["task (old)"], times["task"])]
    print(f"new task physics vs old: {statistics.median(ratios):.2f}x faster (median of paired runs)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
