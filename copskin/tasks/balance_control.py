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
``obs``; ``python -m copskin.cli.tools.balance_controller`` scores it on the evaluation protocol. ``noise > 0`` adds Gaussian action noise of that std (seeded), i.e. what a PPO actor
with this mean would execute while exploring.
"""

from __future__ import annotations

import numpy as np
import torch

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
