"""Simulated recordings: play a probe plan on a simulated hand with hidden parameters.

:func:`simulate_recording` plays the whole plan as one continuous rollout from rest (the
plan's first targets, ``q̇ = 0``), with the same zero-order hold of the targets as
:class:`~copskin.sysid.replay.Replay`, samples the joint angles at the plan's time stamps and
adds Gaussian measurement noise. :func:`hidden_dynamics` draws the per-joint parameters of
such a test hand. Together they are the ground truth for checking identification.
"""

from __future__ import annotations

import math

import numpy as np

from copskin.robot.dynamics import HandDynamics
from copskin.robot.hand_data import JOINT_NAMES

from .probes import ProbePlan
from .recording import SysidRecording
from .replay import hand_model, zoh_controls

__all__ = ["simulate_recording", "hidden_dynamics"]


def hidden_dynamics(kp: float, kv: float, seed: int, spread: float = 1.5,
                    friction: tuple[float, float] = (0.005, 0.04)) -> HandDynamics:
    """Per-joint parameters of a test hand: ``kp·u``, ``kv·u'`` with ``u, u'`` log-uniform in
    ``[1/spread, spread]`` per joint, friction loss uniform in ``friction`` (N·m); damping,
    armature and torque caps nominal."""
    if not spread >= 1:
        raise ValueError(f"spread: expected a factor >= 1, got {spread}")
    rng = np.random.default_rng(seed)
    ls = math.log(spread)
    return HandDynamics(kp=kp * np.exp(rng.uniform(-ls, ls, 16)), kv=kv * np.exp(rng.uniform(-ls, ls, 16)),
                        frictionloss=rng.uniform(friction[0], friction[1], 16))


def simulate_recording(plan: ProbePlan | SysidRecording, dynamics: HandDynamics, noise: float = 1e-3,
                       seed: int = 0, hand_config: dict | None = None,
                       command_delay: float = 0.0) -> SysidRecording:
    """Play ``plan`` on a simulated hand with ``dynamics``; return the recording.

    Args:
        plan: a :class:`ProbePlan` or a plan read from file.
        dynamics: the hidden parameters of the simulated hand.
        noise: standard deviation of the measurement noise on ``q`` (rad).
        seed: seed of the noise.
        hand_config: ``HandConfig`` dict (mounting, timestep); stored in the recording.
        command_delay: seconds between a target and its effect.
    """
    import mujoco
    import mujoco.rollout

    if not (noise >= 0 and math.isfinite(noise)):
        raise ValueError(f"noise: expected a standard deviation >= 0 (rad), got {noise}")
    rec = SysidRecording.from_plan(plan) if isinstance(plan, ProbePlan) else plan
    model = hand_model(hand_config, dynamics)
    h = float(model.opt.timestep)
    t = rec.time
    nstep = int(math.ceil((t[-1] - t[0]) / h)) + 1
    ctrl = zoh_controls(t, rec.q_target, float(t[0]), nstep, h, command_delay)
    data = mujoco.MjData(model)
    jnt = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in JOINT_NAMES]
    qadr = model.jnt_qposadr[jnt]
    data.qpos[qadr] = rec.q_target[0]
    data.time = float(t[0])
    mujoco.mj_forward(model, data)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    s0 = np.empty(mujoco.mj_stateSize(model, spec))
    mujoco.mj_getState(model, data, s0, spec)
    state, _ = mujoco.rollout.rollout(model, data, s0[None], ctrl[None])
    traj = np.concatenate([s0[None, 1 + qadr], state[0][:, 1 + qadr]], axis=0)
    kf = (t - t[0]) / h
    k = np.minimum(np.floor(kf).astype(int), nstep - 1)
    w = (kf - k)[:, None]
    q = traj[k] * (1 - w) + traj[k + 1] * w
    q = q + np.random.default_rng(seed).normal(0.0, noise, q.shape)
    attrs = dict(rec.attrs)
    attrs.update(simulated=True, noise_rad=float(noise))
    return SysidRecording(t.copy(), rec.q_target.copy(), q, list(rec.segments), rec.kp, rec.kv, rec.probe_config,
                          hand_config if hand_config is not None else rec.hand_config, attrs)
