"""A privileged scripted controller for ball balancing: how solvable is the task at all?

Not a baseline of the paper (it reads the simulator's true ball state, without delay or noise)
but a reference for what the hand, its servos and the plate allow. Per control step:

* desired plate slope ``g = kp · e + kd · ė`` (rad), ``e`` the ball's horizontal offset from the
  plate centre and ``ė`` its velocity relative to the plate (world x–y);
* each fingertip ``i`` at horizontal position ``r_i`` (from the plate's default centre) is
  raised by ``Δz_i = g · r_i``: the side the ball is on goes up, so a sliding ball accelerates
  back towards the centre at ≈ 9.81·|g| m/s²;
* the finger's joint targets follow ``q* = q_support + J_i⁺ (0, 0, Δz_i)``, ``J_i`` the (3 × 4)
  positional Jacobian of its fingertip site at the support pose (the tip moves vertically, not
  sideways);
* the action that brings the task's targets to ``q*`` through its action pipeline
  (``q*_t = q*_{t−1} + α s a + (1 − α) Δ_{t−1}``, :mod:`copskin.tasks.actions`):
  ``a = clip((q* − q*_{t−1} − (1 − α) Δ_{t−1}) / (α s), −1, 1)``.

The controller reads the task's state directly, so it implements the rsl-rl inference interface
(``policy(obs) -> actions``, ``reset(dones)``) for :func:`copskin.rl.protocol.rollout` but ignores
``obs``. ``noise > 0`` adds Gaussian action noise of that std (seeded), i.e. what a PPO actor
with this mean would execute while exploring.
"""

from __future__ import annotations

import numpy as np
import torch

from copskin import tasks

from .balance_scene import SUPPORT_Q, TIP_FINGERS

__all__ = ["BallController"]


class BallController:
    """Privileged PD ball controller for a :class:`~copskin.tasks.balance.BalanceTask` (module docstring).

    kp: slope per metre of ball offset (rad/m); kd: slope per m/s of ball velocity (s·rad/m)."""

    is_recurrent = False

    def __init__(self, task, kp: float = 3.0, kd: float = 0.8, noise: float = 0.0, seed: int = 0):
        import mujoco

        if not (kp >= 0 and kd >= 0 and noise >= 0):
            raise ValueError(f"BallController kp/kd/noise: expected non-negative values, got {kp}, {kd}, {noise}")
        self.task, self.kp, self.kd, self.noise = task, float(kp), float(kd), float(noise)
        self.gen = torch.Generator().manual_seed(int(seed))
        m = task.model
        d = mujoco.MjData(m)
        qids = task.qpos_ids.numpy()
        d.qpos[qids] = SUPPORT_Q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        centre = task.plate_default[:2].numpy()
        self.dq_dz = np.zeros((len(TIP_FINGERS), 16))
        self.r = np.zeros((len(TIP_FINGERS), 2))
        for k, f in enumerate(TIP_FINGERS):
            site = m.site(f"fingertip/{f}").id
            jac = np.zeros((3, m.nv))
            mujoco.mj_jacSite(m, d, jac, None, site)
            cols = np.arange(4 * k, 4 * k + 4)  # hardware joint order: index, middle, ring, thumb
            # (hinge joints: the finger's dof columns are its qpos indices)
            self.dq_dz[k, cols] = np.linalg.pinv(jac[:, qids[cols]]) @ np.array([0.0, 0.0, 1.0])
            self.r[k] = d.site_xpos[site][:2] - centre
        self.q_support = task.q_support

    def __call__(self, obs=None) -> torch.Tensor:
        t = self.task
        e = (t.ball_pos() - t.plate_pos())[:, :2].numpy()
        v = (t.ball_linvel() - t.plate_linvel())[:, :2].numpy()
        g = self.kp * e + self.kd * v                          # (N, 2) desired slope
        dz = g @ self.r.T                                      # (N, fingers)
        q = self.q_support.numpy()[None, :] + dz @ self.dq_dz  # (N, 16)
        c = t.cfg.action
        a = (torch.from_numpy(q) - t.targets - (1 - c.alpha) * t.increment) / (c.alpha * c.scale)
        a = a.clamp(-1.0, 1.0).to(torch.float32)
        if self.noise > 0:  # a PPO actor's exploration around this mean
            a = a + self.noise * torch.randn(a.shape, generator=self.gen)
        return a

    def reset(self, dones=None) -> None:
        pass


def evaluate(trials: int = 10, kp: float = 3.0, kd: float = 0.8, seed: int = 0, noise: float = 0.0,
             balls: bool = True, **overrides) -> list[dict]:
    """Time-to-fall of the controller on the paper's protocol (one row per evaluation ball and
    ``overall``, :func:`copskin.rl.protocol.summarize`; ``balls=False`` skips them) plus a ``train``
    row on the randomized training ball; seeded like ``copskin eval``. ``overrides`` go to
    ``tasks.make``."""
    from copskin.rl.protocol import EVAL_SEED_OFFSET, protocol_for, rollout, summarize

    proto = protocol_for("balance", trials=trials)
    conds = [(c.name, c.group, c.overrides) for c in proto.conditions] if balls else []
    conds.append(("train", "train", {}))
    recs, groups = {}, {}
    for k, (name, group, over) in enumerate(conds):
        env = tasks.make("balance", num_envs=trials, obs="cop", seed=seed + EVAL_SEED_OFFSET + k,
                         **{**over, **overrides})
        r = rollout(BallController(env, kp=kp, kd=kd, noise=noise, seed=seed), env)
        recs[name] = {key: r[key].tolist() for key in ("time_s", "terminated", "diverged")}
        groups[name] = group
    return summarize("time_to_fall", recs, groups)


def main(argv=None) -> int:
    """``python -m copskin.tasks.balance_control [--trials N] [--kp KP] [--kd KD] [--noise STD]
    [--train-only] [--set KEY=VALUE ...]``: a markdown table."""
    import argparse

    import yaml

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--trials", type=int, default=10)
    p.add_argument("--kp", type=float, default=3.0)
    p.add_argument("--kd", type=float, default=0.8)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--noise", type=float, default=0.0, help="Gaussian action noise std (exploration)")
    p.add_argument("--train-only", action="store_true", help="only the randomized training ball")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="task config override (YAML value), e.g. --set joint_offset_targets=true")
    a = p.parse_args(argv)
    over = {}
    for kv in a.set:
        if "=" not in kv:
            raise SystemExit(f"--set: expected KEY=VALUE, got {kv!r}")
        k, v = kv.split("=", 1)
        over[k.strip()] = yaml.safe_load(v)
    torch.set_num_threads(1)
    rows = evaluate(a.trials, a.kp, a.kd, a.seed, a.noise, not a.train_only, **over)
    print(f"| privileged controller (kp {a.kp}, kd {a.kd}, noise {a.noise}) | " + " | ".join(r["condition"] for r in rows) + " |")
    print("|---" * (len(rows) + 1) + "|")
    print("| time-to-fall (s) | " + " | ".join(f"{r['time_to_fall_mean']:.2f} ± {r['time_to_fall_std']:.2f}"
                                              for r in rows) + " |")
    print("| fell | " + " | ".join(f"{r['fell']:.2f}" for r in rows) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
