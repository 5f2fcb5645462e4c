"""A scripted insertion: carry the held peg straight down by moving the whole hand down.

The physics check "a scripted downward motion of a held peg over an aligned hole reaches
success": the policy's actions stay zero (the PD servos keep the stored grasp's targets),
and every control period the palm body of each running environment is lowered by ``v·dt``
(the task built with ``hand_lift=True``: the palm rides a vertical slide joint with a stiff
position servo, whose set point the script lowers by ``v·dt`` per control period). Only the
pads' contact and friction move the peg; it enters the hole if it is aligned and stays held,
and the task's own success test (goal reached while ≥ 2 tip pads touch) ends the episode.

Findings that shaped this script: moving the *fingertips* down by damped least squares on
the pad Jacobians does not carry the peg — the curled fingers of this top-down pinch are
near-singular for vertical motion, the pads roll sideways and the peg is pushed off the
hole's axis by 1–2 cm within a second; relaxing the thumb to let the peg slide (controlled
slip) drops it in a stick–slip jump ~8 mm off axis onto the rim; teleporting the fixed palm
(per-simulation ``body_pos``) moves the pads without a velocity, so friction does not carry
the peg and the pads slide down the handle onto the head. A policy has to learn a
better in-hand translation than either; this script only checks the peg, the hole and the
success logic under real contact.
"""

from __future__ import annotations

import torch

__all__ = ["run_scripted"]


def run_scripted(env, seconds: float = 6.0, speed: float = 0.01, on_step=None) -> dict:
    """Step ``env`` (an :class:`~copskin.tasks.insertion.InsertionTask`) with zero actions
    while lowering each running environment's hand at ``speed`` (m/s) for up to ``seconds``.

    Returns per environment ``success`` (bool), ``time`` (s of the first success, NaN if
    none), ``d_min`` (the closest goal distance, m) and ``yaw_error`` (|rad|, the peg's yaw off
    the nearest orientation that fits its hole, :meth:`~.insertion.InsertionTask.yaw_error`, at
    the last control step before its episode ended, or at the end). An environment stops moving
    once its episode ends (the task resets it)."""
    if not speed >= 0:
        raise ValueError(f"run_scripted speed: expected a speed >= 0 (m/s), got {speed}")
    N = env.num_envs
    steps = int(round(seconds / env.control_dt))
    success = torch.zeros(N, dtype=torch.bool)
    t_succ = torch.full((N,), float("nan"), dtype=torch.float64)
    dmin = env.goal_vector().norm(dim=-1).clone()
    alive = torch.ones(N, dtype=torch.bool)
    yaw_err = env.yaw_error().abs().clone()
    if env.lift is None:
        raise ValueError("run_scripted env: expected an insertion task made with hand_lift=True")
    qadr, act = env.lift
    zeros = torch.zeros((N, 16))
    for t in range(steps):
        idx = alive.nonzero().flatten()
        env.backend.ctrl[idx, act] -= speed * env.control_dt
        yaw_before = env.yaw_error().abs()
        _, _, dones, _ = env.step(zeros)
        # the task's reference for "dropped" follows the hand
        base_z = torch.from_numpy(env.backend.field("body_pos")[:, env.ids.palm_body, 2].copy())
        env.palm_pos[:, 2] = base_z + env.backend.qpos[:, qadr]
        ended = dones.bool() & alive
        new = ended & env.last_success
        t_succ[new] = env.last_time[new]
        success |= new
        yaw_err = torch.where(ended, yaw_before, torch.where(alive, env.yaw_error().abs(), yaw_err))
        alive &= ~dones.bool()
        dmin = torch.where(alive, torch.minimum(dmin, env.goal_vector().norm(dim=-1)), dmin)
        if on_step is not None:
            on_step(env, t)
        if not bool(alive.any()):
            break
    return {"success": success, "time": t_succ, "d_min": dmin, "yaw_error": yaw_err}
