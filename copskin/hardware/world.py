"""The emulated "real" world: one MuJoCo simulation behind a XELA server and a hand, stepped.

:class:`EmulatedWorld` owns an ``MjModel``/``MjData`` (an evaluation trial's, from the task's
batch: same scene, same Table 7 draws) and the gap of a :class:`~.world_config.WorldConfig`.
It is reached only the way a real hand is: raw counts through a real WebSocket XELA server
(:class:`~.emulator.XelaEmulator` in ``manual`` mode) that a :class:`~.xela.XelaClient` reads,
and joint angles / targets through :class:`WorldHand` (a :class:`~.hand.Hand`).

Time is simulated and stepped (``clock()``, seconds from the trial start), never waited on:
:meth:`EmulatedWorld.advance_to` steps the physics ``timestep`` by ``timestep`` and, at each
step boundary ``t_n``,

1. applies the commands that are due (a command at ``t`` takes effect at
   ``t + actuators.command_delay_s``, at the first step that starts at or after it);
2. ``mj_step`` then ``mj_forward`` (the sensors describe the new state; the state and the
   trajectory are those of ``mj_step`` alone), records ``q(t_n)`` and the contact
   (:class:`copskin.sim.contact.SimCoP`) of the observed modules;
3. sends every stream frame whose send time ``t_k = k / rate_hz + U(0, jitter_s)`` is
   ``≤ t_n``: the skin as it was at ``t_k − stream.delay_s`` (the newest record at or before
   it) → :class:`WorldSkin` counts → a WebSocket frame, and waits until the client has
   handled it. The client's clock reads ``t_k`` while it does, so the frame's ``arrival`` (and
   every age the deploy loop computes) is in simulated time.

So a control loop that calls ``clock()`` and ``advance_to`` for its sleeps (the deploy loop,
:func:`copskin.hardware.deploy.run_loop` with ``clock`` and ``sleep``) runs in lock-step, as
fast as the machine computes, through the same client, calibration, CoP, policy and safety
code as on hardware.

:class:`WorldSkin` (:mod:`.world_skin`) turns the simulated contact into the skin's counts.
"""

from __future__ import annotations

import collections
import math
import threading

import numpy as np

from copskin.robot.dynamics import joint_dof_ids
from copskin.robot.hand_data import JOINT_NAMES
from copskin.sim.contact import SimCoP

from .emulator import XelaEmulator
from .hand import Hand, HandState
from .protocol import Layout
from .sources import FrameSource
from .world_config import WorldConfig
from .world_skin import WorldSkin, world_response

__all__ = ["WorldSkin", "EmulatedWorld", "WorldHand", "actuator_values", "world_response"]

_EPS = 1e-9


class _ManualSource(FrameSource):
    """The emulator's source in manual mode: frames are pushed, never pulled."""

    def __init__(self, layout: Layout):
        self.layout, self.rate = layout, None

    def frame(self, index, t):  # pragma: no cover - manual emulators never pull
        raise RuntimeError("manual source: frames are pushed with XelaEmulator.push")


def actuator_values(model) -> dict[str, np.ndarray]:
    """The hand's servo parameters in ``model`` (``kp``, ``kv``, ``damping``, ``frictionloss``;
    ``(16,)`` each, canonical joint order)."""
    act, dof = joint_dof_ids(model)
    return {"kp": model.actuator_gainprm[act, 0].copy(), "kv": -model.actuator_biasprm[act, 2].copy(),
            "damping": model.dof_damping[dof].copy(), "frictionloss": model.dof_frictionloss[dof].copy()}


def _set_actuators(model, values: dict) -> None:
    act, dof = joint_dof_ids(model)
    model.actuator_gainprm[act, 0] = values["kp"]
    model.actuator_biasprm[act, 1] = -values["kp"]
    model.actuator_biasprm[act, 2] = -values["kv"]
    model.dof_damping[dof] = values["damping"]
    model.dof_frictionloss[dof] = values["frictionloss"]


class EmulatedWorld:
    """One trial's world (module docstring).

    Args:
        model, data: the trial's ``MjModel`` / ``MjData`` (owned from now on; ``data`` holds
            the initial state, after ``mj_forward``).
        cfg: the gap (:class:`~.world_config.WorldConfig`).
        modules: the sensed modules (the ``contact/<module>`` sensors of the scene); empty: a
            hand-only world (no skin, no stream; :func:`hand_world`, for actuator identification).
        initial_targets: ``(16,)`` joint targets the servos hold at ``t = 0`` (rad).
        nominal: the actuator values of ``actuators.base = "nominal"`` (``actuator_values``
            shape; default: the model's own).
        trial: offsets the noise seeds.
        referee: optional ``referee(data, t) → bool`` (e.g. "the ball fell"; ``t`` the world's
            time, s), evaluated by :meth:`check` once per new state, never seen by the policy
            (:mod:`.world_tasks`: the tasks' referees).
    """

    def __init__(self, model, data, cfg: WorldConfig, modules, initial_targets, nominal: dict | None = None,
                 trial: int = 0, referee=None):
        import mujoco

        cfg.validate()
        self.mujoco, self.model, self.data, self.cfg = mujoco, model, data, cfg
        self.dt = float(model.opt.timestep)
        self._qadr = np.array([model.jnt_qposadr[model.joint(j).id] for j in JOINT_NAMES])
        self._act = np.array([model.actuator(j).id for j in JOINT_NAMES])
        a = cfg.actuators
        base = actuator_values(model) if a.base == "trial" or nominal is None else {k: np.asarray(v, float).copy()
                                                                                    for k, v in nominal.items()}
        self.actuators = {"kp": base["kp"] * a.kp_scale, "kv": base["kv"] * a.kv_scale,
                          "damping": base["damping"] * a.damping_scale,
                          "frictionloss": base["frictionloss"] * a.frictionloss_scale}
        _set_actuators(model, self.actuators)
        q0 = np.asarray(initial_targets, dtype=np.float64)
        if q0.shape != (16,) or not np.all(np.isfinite(q0)):
            raise ValueError(f"initial_targets: expected 16 finite joint targets (rad), got shape {q0.shape}")
        self.initial_targets = q0.copy()
        data.ctrl[self._act] = q0
        mujoco.mj_forward(model, data)
        if modules:
            self.reader = SimCoP(model, modules=modules, normal_only=cfg.skin.normal_only)
            self.skin = WorldSkin(cfg, self.reader.modules, trial=trial)
            self.layout = self.skin.layout
        else:  # a hand-only world (actuator identification): no skin, no stream
            self.reader = self.skin = self.layout = None
        self.referee = referee
        self.rng = np.random.default_rng([cfg.seed, 3, trial])
        self.steps = 0
        self._now = 0.0
        self._commands: collections.deque = collections.deque()
        keep = int(math.ceil(max(cfg.stream.delay_s, cfg.joints.delay_s, 0.0) / self.dt)) + 4
        self._q_hist: collections.deque = collections.deque(maxlen=keep)
        self._c_hist: collections.deque = collections.deque(maxlen=keep)
        self._record()
        self.emulator = self.client = None
        self.frames = 0
        self.ended_at: float | None = None
        self._checked = 0  # the step count of the last referee call (the initial state is not judged)
        st = cfg.stream
        # the stream runs before the trial: the first frame is sent one period (plus the latency) early
        self._k = -int(math.ceil((st.delay_s + st.jitter_s) * st.rate_hz - 1e-9)) - 1
        self._next_send = self._send_time(self._k)

    # clock ---------------------------------------------------------------------------------
    def clock(self) -> float:
        """Simulated seconds since the trial start (the send time while a frame is delivered)."""
        return self._now

    @property
    def sim_time(self) -> float:
        return self.steps * self.dt

    # stream --------------------------------------------------------------------------------
    def connect(self, client_factory, timeout: float = 10.0):
        """Start the XELA server (manual frames) and a client ``client_factory(url, clock)``
        connected to it; returns the client (the caller owns it and stops it)."""
        if self.skin is None:
            raise RuntimeError("world: a hand-only world (no sensed modules) has no XELA stream to connect to")
        self.emulator = XelaEmulator(_ManualSource(self.layout), port=0, manual=True).start_background()
        client = client_factory(self.emulator.url, self.clock)
        self.client = client
        client.start()
        if not client.wait_for(lambda s: s.welcomes >= 1, timeout) or not _wait(lambda: self.emulator.clients >= 1,
                                                                                 timeout):
            raise RuntimeError(f"world: the client did not connect to the emulated XELA server at "
                               f"{self.emulator.url} within {timeout:g} s ({client.explain()})")
        return client

    def close(self) -> None:
        if self.emulator is not None:
            self.emulator.stop_background()
            self.emulator = None

    def _send_time(self, k: int) -> float:
        st = self.cfg.stream
        jitter = self.rng.uniform(0.0, st.jitter_s) if st.jitter_s > 0 else 0.0
        return k / st.rate_hz + jitter

    def _deliver(self, counts: np.ndarray, t_send: float) -> None:
        """Send one frame at ``t_send`` and wait until the client has handled it."""
        if self.emulator is None or self.client is None:
            raise RuntimeError("world: connect() a client before stepping the stream")
        self._now = t_send
        temp = np.full(self.layout.num_taxels, self.skin.temperature(t_send))
        target = self.frames + 1
        self.emulator.push(counts, t=_UNIX0 + t_send, temp=temp)
        ok = self.client.wait_for(lambda s: s.accepted + s.regressions + sum(s.rejected.values()) >= target, 5.0)
        self.frames = target
        if not ok:
            raise RuntimeError(f"world: the client did not handle frame {target} within 5 s ({self.client.explain()})")

    def idle_frames(self, n: int, before: float = 0.0) -> None:
        """``n`` frames of the untouched skin (zero force) ending ``before`` seconds before the
        stream's first trial frame, at the stream rate, at the start temperature (a tare window)."""
        if not (isinstance(n, int) and n >= 1):
            raise ValueError(f"n: expected an integer >= 1 frames, got {n!r}")
        rate = self.cfg.stream.rate_hz
        t_end = self._k / rate - before
        zero = np.zeros((self.layout.num_taxels, 3))
        for i in range(n):
            t = t_end - (n - i) / rate
            temp = np.full(self.layout.num_taxels, self.skin.temperature(0.0))
            counts = self.skin.response.counts(zero, temp=temp)[0]
            self._deliver(counts, t)
        self._now = self.sim_time

    def _emit_due(self) -> None:
        """Send every frame due by the current step boundary (module docstring, step 3)."""
        st = self.cfg.stream
        if self.skin is None:  # hand-only: no stream
            self._now = self.sim_time
            return
        while self._next_send <= self.sim_time + _EPS:
            contact = self._lookup(self._c_hist, self._next_send - st.delay_s)
            self._deliver(self.skin.counts(self.skin.forces(contact), self._next_send), self._next_send)
            self._k += 1
            self._next_send = max(self._send_time(self._k), self._next_send)
        self._now = self.sim_time

    def start(self) -> None:
        """Send the frames due at ``t = 0`` (the stream was running before the trial)."""
        self._emit_due()

    # physics -------------------------------------------------------------------------------
    def _record(self) -> None:
        t = self.sim_time
        self._q_hist.append((t, self.data.qpos[self._qadr].copy(), self.data.actuator_force[self._act].copy()))
        if self.reader is not None:
            self._c_hist.append((t, self.reader.from_data(self.data)))

    @staticmethod
    def _lookup(hist, t: float):
        """The newest record at or before ``t`` (the oldest kept if ``t`` is earlier)."""
        for rec in reversed(hist):
            if rec[0] <= t + _EPS:
                return rec[1] if len(rec) == 2 else rec
        rec = hist[0]
        return rec[1] if len(rec) == 2 else rec

    def advance_to(self, t: float) -> None:
        """Step the world to trial time ``t`` (s; at least the current time), delivering the
        stream on the way (module docstring)."""
        n = int(round(t / self.dt))
        while self.steps < n:
            t0 = self.sim_time
            while self._commands and self._commands[0][0] <= t0 + _EPS:
                self.data.ctrl[self._act] = self._commands.popleft()[1]
            self.mujoco.mj_step(self.model, self.data)
            self.mujoco.mj_forward(self.model, self.data)
            self.steps += 1
            self._record()
            self._emit_due()
        self._now = self.sim_time

    def sleep(self, seconds: float) -> None:
        """The deploy loop's ``sleep``: advance the world by ``seconds`` of simulated time."""
        self.advance_to(self._now + max(0.0, float(seconds)))

    def check(self) -> bool:
        """Run the referee on the current state (once per state: a second call at the same time,
        or a call before the first step, only returns the verdict so far); the first time it says
        yes is :attr:`ended_at`. The simulator judges a state after each step, never the reset."""
        if self.ended_at is None and self.referee is not None and self.steps > self._checked:
            self._checked = self.steps
            if self.referee(self.data, self.sim_time):
                self.ended_at = self.sim_time
        return self.ended_at is not None

    @property
    def fell_at(self) -> float | None:
        """:attr:`ended_at` under balancing's name (the time the ball fell)."""
        return self.ended_at

    # hand ----------------------------------------------------------------------------------
    def read_joints(self) -> tuple[np.ndarray, np.ndarray]:
        """``(q, tau)`` as read now: ``joints.delay_s`` old, ``q`` with ``joints.noise_rad`` noise."""
        j = self.cfg.joints
        _, q, tau = self._lookup(self._q_hist, self._now - j.delay_s)
        if j.noise_rad > 0:
            q = q + self.rng.normal(0.0, j.noise_rad, 16)
        return q.copy(), tau.copy()

    def command(self, q_target) -> None:
        q = np.asarray(q_target, dtype=np.float64)
        if q.shape != (16,) or not np.all(np.isfinite(q)):
            raise ValueError(f"q_target: expected 16 finite joint targets (rad), got shape {q.shape}")
        self._commands.append((self._now + self.cfg.actuators.command_delay_s, q.copy()))


class WorldHand(Hand):
    """The world's hand: joint readings and commands through :class:`EmulatedWorld`
    (delays, noise and the world's actuators); ``targets`` are the servos' held targets."""

    def __init__(self, world: EmulatedWorld):
        self.world = world

    @property
    def targets(self) -> np.ndarray:
        return self.world.initial_targets.copy()

    def read(self) -> HandState:
        q, tau = self.world.read_joints()
        return HandState(q, tau, self.world.clock())

    def command(self, q_target) -> None:
        self.world.command(q_target)


#: Unix time of every trial's t = 0 in the frames' ``time`` field (any fixed epoch would do)
_UNIX0 = 1.7e9


def _wait(predicate, timeout: float) -> bool:
    ev = threading.Event()
    for _ in range(int(timeout / 0.005) + 1):
        if predicate():
            return True
        ev.wait(0.005)
    return bool(predicate())
