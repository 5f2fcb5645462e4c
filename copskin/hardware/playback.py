"""Play a ``copskin sysid probe`` plan on a :class:`~.hand.Hand` and record it (the sysid schema).

:func:`play_plan` is the bring-up step between ``sysid probe`` and ``sysid fit``: at each plan
row ``i`` (plan time ``t_i``) it waits until ``t_i`` on the given clock, reads the hand
(``q`` as the hand reports it: on a real hand or the emulated world, late and noisy), then
commands ``q_target[i]``; the row of the recording is ``(time = clock − start, q_target[i],
q)``. Before the plan's clock starts, the hand is sent the plan's first targets and held
there for ``lead_in`` seconds (a hand does not start at the plan's rest pose). The result is a
:class:`~copskin.sysid.recording.SysidRecording` with the plan's gains, segments and config,
and the hand's mounting as ``hand_config`` (the fit replays in that hand).

What the fit then sees as a *command delay* is the whole latency between a recorded target
and the recorded reading of its effect: the servo's command delay plus the age of the joint
reading (the recorded ``q`` at ``t_i`` is the hand's angle at ``t_i − joint delay``), e.g.
10 ms + 10 ms in ``real.yaml``'s world.

:func:`hand_world` is the emulated world's hand alone (:class:`~.world.EmulatedWorld` with
no sensed module): the bare hand model of ``copskin.sysid.replay`` (the same model the fit
replays in) on the mounting of ``hand_config``, its servos the nominal actuators for the
plan's gains scaled by ``real.yaml``'s ``actuators`` section (kp ×0.85, kv ×1.3, damping ×1.5,
friction loss ×2, 10 ms command delay), its joints read through ``joints`` (10 ms, 2 mrad).
:func:`world_truth` is that hand's true parameters as a :class:`~copskin.robot.dynamics.HandDynamics`.

The safety layer of ``deploy`` is not applied: probe plans stay 0.05 rad inside the joint
limits by construction, and a probe's step is a jump the safety layer's per-tick limit would
smooth away (a real playback with a rate limit must record the targets it actually sent).
"""

from __future__ import annotations

import time as _time

import numpy as np

from .hand import Hand
from .world_config import WorldConfig

__all__ = ["play_plan", "hand_world", "world_truth", "WORLD_PARAMETERS"]

#: the actuator fields real.yaml scales (EmulatedWorld's ``actuators``)
WORLD_PARAMETERS = ("kp", "kv", "damping", "frictionloss")


def world_truth(cfg: WorldConfig, kp: float, kv: float):
    """The world hand's servos for gains ``kp``, ``kv``: the nominal ``HandDynamics(kp, kv)``
    with ``cfg.actuators``' factors on ``kp``, ``kv``, ``damping``, ``frictionloss`` (what
    :class:`~.world.EmulatedWorld` sets with ``base = "nominal"``)."""
    from dataclasses import replace

    from copskin.robot.dynamics import HandDynamics

    cfg.validate()
    if cfg.actuators.base != "nominal":
        raise ValueError(f"actuators.base: a hand-only world has no simulator trial; expected 'nominal', got "
                         f"{cfg.actuators.base!r}")
    nom = HandDynamics(kp=float(kp), kv=float(kv)).per_joint()
    a = cfg.actuators
    return replace(HandDynamics(**nom), kp=nom["kp"] * a.kp_scale, kv=nom["kv"] * a.kv_scale,
                   damping=nom["damping"] * a.damping_scale, frictionloss=nom["frictionloss"] * a.frictionloss_scale)


def hand_world(cfg: WorldConfig, kp: float, kv: float, initial_targets, hand_config: dict | None = None,
               trial: int = 0):
    """The world's hand alone (module docstring), at rest at ``initial_targets`` (16 rad)."""
    import mujoco

    from copskin.robot.dynamics import HandDynamics
    from copskin.robot.hand_data import JOINT_NAMES
    from copskin.sysid.replay import hand_model

    from .world import EmulatedWorld

    world_truth(cfg, kp, kv)  # validates base
    model = hand_model(hand_config, HandDynamics(kp=float(kp), kv=float(kv)))
    data = mujoco.MjData(model)
    q0 = np.asarray(initial_targets, dtype=np.float64)
    if q0.shape != (16,) or not np.all(np.isfinite(q0)):
        raise ValueError(f"initial_targets: expected 16 finite joint angles (rad), got shape {q0.shape}")
    data.qpos[[model.jnt_qposadr[model.joint(j).id] for j in JOINT_NAMES]] = q0
    mujoco.mj_forward(model, data)
    nominal = {k: v for k, v in HandDynamics(kp=float(kp), kv=float(kv)).per_joint().items() if k in WORLD_PARAMETERS}
    return EmulatedWorld(model, data, cfg, (), q0, nominal=nominal, trial=trial)


def play_plan(plan, hand: Hand, clock=None, sleep=None, lead_in: float = 1.0, hand_config: dict | None = None,
              attrs: dict | None = None, progress=None):
    """Play ``plan`` (a :class:`~copskin.sysid.recording.SysidRecording` without ``q`` or a
    :class:`~copskin.sysid.probes.ProbePlan`) on ``hand``; returns the recording.

    Args:
        hand: any :class:`~.hand.Hand` (a driver, :class:`~.world.WorldHand`).
        clock, sleep: seconds now / wait (default ``time.monotonic`` / ``time.sleep``; the world
            passes its simulated ``clock`` and ``sleep``).
        lead_in: seconds the plan's first targets are held before its clock starts (>= 0).
        hand_config: the hand's ``HandConfig`` dict (mounting, timestep), stored for the fit.
        attrs: extra root attributes of the recording (merged over the plan's).
        progress: optional ``progress(i, n)`` after each row.
    """
    from copskin.sysid.probes import ProbePlan
    from copskin.sysid.recording import SysidRecording

    rec = SysidRecording.from_plan(plan) if isinstance(plan, ProbePlan) else plan
    if rec.q is not None:
        raise ValueError("plan: expected a probe plan (no q), got a recording")
    if not (lead_in >= 0 and np.isfinite(lead_in)):
        raise ValueError(f"lead_in: expected seconds >= 0, got {lead_in}")
    clock = _time.monotonic if clock is None else clock
    sleep = _time.sleep if sleep is None else sleep
    t_plan = rec.time - rec.time[0]
    n = len(t_plan)
    hand.command(rec.q_target[0])
    sleep(lead_in)
    start = clock()
    times, qs = np.empty(n), np.empty((n, 16))
    for i in range(n):
        wait = start + t_plan[i] - clock()
        if wait > 0:
            sleep(wait)
        st = hand.read()
        times[i] = clock() - start
        qs[i] = st.q
        hand.command(rec.q_target[i])
        if progress is not None:
            progress(i + 1, n)
    out = dict(rec.attrs)
    out.update(attrs or {})
    return SysidRecording(times + rec.time[0], rec.q_target.copy(), qs, list(rec.segments), rec.kp, rec.kv,
                          rec.probe_config, hand_config if hand_config is not None else rec.hand_config, out)
