"""Replay a recording's commanded targets in the hand model, for many parameter sets at once.

Two ways to cut the recording into rollouts (``mode``):

* ``"continuous"`` (default): one rollout over the whole recording from its first sample
  (``q`` measured there, ``q̇ = 0``). The simulated hand settles, creeps and sticks exactly as
  it would from that start, so no initial state inside the recording has to be guessed.
* ``"segments"``: each probe segment's body is simulated on its own from the recorded state
  at its ``body_start`` (``q`` = the mean measured angle over the last ``settle_window`` s of
  the hold before it, ``q̇ = 0``). More parallel, but a joint still creeping under gravity at
  the end of a hold (MuJoCo's friction loss is a soft constraint) gives the replay an initial
  error of up to ~1 mrad (measured, 0.5 s holds), which biases the identification.

Every sim step ``k`` (timestep ``h`` of the hand config) applies, as ``ctrl``, the latest
recorded target whose time stamp plus ``command_delay`` is at most ``t0 + k h`` (zero-order
hold, as a hand's controller keeps its last command). Simulated angles are interpolated
linearly at the recorded time stamps.

All (parameter set × chunk) pairs of equal length run in one rollout call of a
``mujoco.rollout.Rollout`` pool across ``threads`` threads; rollout is stateless, so the
initial states are passed in. The model is the hand alone (no contact sensors, no taxel
sites, no self-collision): the probes move free fingers. A *rollout* in the counts below is
one parameter set simulated over the whole replay.
"""

from __future__ import annotations

import math
import os
from dataclasses import replace

import numpy as np

from copskin.robot.allegro import HandConfig, build_model
from copskin.robot.dynamics import HandDynamics, apply_to_model
from copskin.robot.hand_data import JOINT_NAMES

from .recording import SysidRecording

__all__ = ["Replay", "zoh_controls", "hand_model"]


def hand_model(hand_config: dict | None, dynamics: HandDynamics | None = None):
    """The bare hand (``MjModel``) of a ``HandConfig`` dict, with ``dynamics`` applied."""
    cfg = HandConfig.from_dict(hand_config) if hand_config else HandConfig()
    cfg = replace(cfg, modules=[], taxel_sites=False, self_collision=False, sense=None)
    model = build_model(cfg)
    if dynamics is not None:
        apply_to_model(model, dynamics)
    return model


def zoh_controls(time: np.ndarray, targets: np.ndarray, t0: float, nstep: int, h: float,
                 delay: float = 0.0) -> np.ndarray:
    """``(nstep, 16)`` controls: at step ``k`` the latest target with ``time + delay <= t0 + k h``
    (the first target before any has arrived)."""
    ts = t0 + h * np.arange(nstep)
    idx = np.searchsorted(time + delay, ts + 1e-9, side="right") - 1
    return targets[np.clip(idx, 0, len(time) - 1)]


class Replay:
    """Simulate ``rec``'s targets for parameter sets given as ``HandDynamics``.

    Args:
        rec: the recording (with ``q``; the initial states come from it).
        hand_config: ``HandConfig`` as a dict (mounting, gravity, timestep); default
            ``rec.hand_config`` or the default hand.
        mode: ``"continuous"`` or ``"segments"`` (module docstring).
        threads: rollout threads (default the CPU count).
        command_delay: seconds between a recorded target and its effect.
        settle_window: seconds of the hold averaged for a segment's initial angles.
    """

    def __init__(self, rec: SysidRecording, hand_config: dict | None = None, mode: str = "continuous",
                 threads: int | None = None, command_delay: float = 0.0, settle_window: float = 0.1):
        import mujoco

        if rec.q is None:
            raise ValueError("rec: expected a recording with measured q, got a plan")
        if mode not in ("continuous", "segments"):
            raise ValueError(f"mode: expected 'continuous' or 'segments', got {mode!r}")
        if not (command_delay >= 0 and math.isfinite(command_delay)):
            raise ValueError(f"command_delay: expected seconds >= 0, got {command_delay}")
        self.rec, self.mode = rec, mode
        self.model = hand_model(hand_config if hand_config is not None else rec.hand_config)
        self.h = float(self.model.opt.timestep)
        self.threads = max(1, int(threads or os.cpu_count() or 1))
        self._spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        self._nstate = mujoco.mj_stateSize(self.model, self._spec)
        jnt = [mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in JOINT_NAMES]
        self._qadr = 1 + self.model.jnt_qposadr[jnt]  # state = [time, qpos, qvel, ...]
        data = mujoco.MjData(self.model)
        t, q, qt = rec.time, rec.q, rec.q_target
        if mode == "continuous":
            chunks = [(np.arange(len(t)), np.array([0]))]
        else:
            chunks = []
            for s in rec.segments:
                rows = np.nonzero((t >= s.body_start - 1e-9) & (t < s.end - 1e-9))[0]
                if len(rows) < 2:
                    raise ValueError(f"rec: segment {s.kind} {s.joints} holds fewer than 2 recorded samples")
                t0 = float(t[rows[0]])
                chunks.append((rows, np.nonzero((t >= t0 - settle_window - 1e-9) & (t <= t0 + 1e-9))[0]))
        self.covered = np.zeros(len(t), dtype=bool)
        self.rows, self.init, self.ctrl, self.interp = [], [], [], []
        for rows, hold in chunks:
            t0 = float(t[rows[0]])
            data.qpos[:] = 0
            data.qvel[:] = 0
            data.qpos[self._qadr - 1] = q[hold].mean(axis=0)
            data.time = t0
            mujoco.mj_forward(self.model, data)
            state = np.empty(self._nstate)
            mujoco.mj_getState(self.model, data, state, self._spec)
            kf = (t[rows] - t0) / self.h
            nstep = max(1, int(math.ceil(kf[-1])))
            k = np.minimum(np.floor(kf).astype(int), nstep - 1)
            self.rows.append(rows)
            self.init.append(state)
            self.ctrl.append(zoh_controls(t, qt, t0, nstep, self.h, command_delay))
            self.interp.append((k, kf - k))
            self.covered[rows] = True
        self._datas = [mujoco.MjData(self.model) for _ in range(self.threads)]
        self._pool = None
        self._models: list = []
        self.rollouts = 0
        self.steps_per_rollout = sum(len(c) for c in self.ctrl)

    def _model_pool(self, n: int) -> list:
        import copy

        while len(self._models) < n:
            self._models.append(copy.copy(self.model))
        return self._models[:n]

    def simulate(self, dynamics: list[HandDynamics]) -> np.ndarray:
        """Simulated ``q`` for each parameter set: ``(nsets, rows, 16)`` over all recorded rows
        (NaN on rows no chunk covers: the holds before segment bodies in ``"segments"`` mode)."""
        import mujoco.rollout

        if len(dynamics) == 0:
            raise ValueError("dynamics: expected at least one parameter set")
        models = self._model_pool(len(dynamics))
        for m, d in zip(models, dynamics):
            apply_to_model(m, d)
        out = np.full((len(models), len(self.rec.time), 16), np.nan)
        by_len: dict[int, list[int]] = {}
        for i, c in enumerate(self.ctrl):
            by_len.setdefault(len(c), []).append(i)
        for nstep, segs in by_len.items():
            batch_models = [m for m in models for _ in segs]
            init = np.tile(np.stack([self.init[i] for i in segs]), (len(models), 1))
            ctrl = np.tile(np.stack([self.ctrl[i] for i in segs]), (len(models), 1, 1))
            if self._pool is None:
                self._pool = mujoco.rollout.Rollout(nthread=self.threads)
            state, _ = self._pool.rollout(batch_models, self._datas, init, ctrl)
            qs = state[:, :, self._qadr].reshape(len(models), len(segs), nstep, 16)
            for n, i in enumerate(segs):
                traj = np.concatenate([np.broadcast_to(self.init[i][self._qadr], (len(models), 1, 16)),
                                       qs[:, n]], axis=1)  # (sets, nstep + 1, 16): q at t0 + k h
                k, w = self.interp[i]
                out[:, self.rows[i]] = traj[:, k] * (1 - w)[None, :, None] + traj[:, k + 1] * w[None, :, None]
        self.rollouts += len(dynamics)
        return out

    def close(self) -> None:
        """Free the rollout thread pool (it is reused between calls otherwise)."""
        if self._pool is not None:
            self._pool.close()
            self._pool = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
