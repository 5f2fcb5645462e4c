"""One MuJoCo simulation of the hand serving both the XELA stream and the emulated hand.

:class:`HandSimulation` owns an ``MjModel``/``MjData`` of the hand (``copskin.robot``; any
scene built on :func:`copskin.robot.allegro.build`) and advances it to the wall clock on
demand, under a lock, from whichever thread asks: the emulator's producer (through
:class:`SimForces`) and the control loop (through :class:`SimHand`). So touch follows motion:
a target commanded to the :class:`SimHand` moves the simulated fingers, and the next XELA
frames report the contacts of the moved fingers.

* :class:`SimForces` (:class:`~.sources.ForceSource`): per module, the simulated CoP
  (:class:`copskin.sim.contact.SimCoP`: netforce contact sensors → force and point in ``S``)
  → ``cop_to_taxels`` (``SimCoP.taxels``) → sensor-frame taxel forces ``(T, 3)`` in module
  order; feed it to :class:`~.sources.ResponseSource` for counts. Full 3D forces by default
  (a real skin also feels shear); ``normal_only=True`` keeps the paper's normal component.
* :class:`SimHand` (:class:`~.hand.Hand`): ``read`` → joint angles ``qpos`` and actuator
  torques, canonical order; ``command`` → the PD position actuators' targets.

Time: simulation time follows ``clock() − start`` (``clock`` defaults to ``time.monotonic``;
tests pass a fake one). One call advances at most ``max_lag`` seconds; beyond that the
simulation drops the backlog (counted in ``dropped_steps``) rather than freeze its callers.

:func:`probe_scene` is a ready scene without a task: the hand holding a pose and the
``copskin.sim.probe`` probe pressing one pad with a force that may vary in time.
"""

from __future__ import annotations

import math
import threading
import time
from typing import Callable

import numpy as np

from copskin.robot.allegro import compile_model
from copskin.robot.hand_data import JOINT_NAMES
from copskin.sim.contact import SimCoP
from copskin.sim.probe import HOLD_POSE, plan_presses, probe_spec

from .hand import Hand, HandState
from .protocol import Layout
from .sources import ForceSource

__all__ = ["HandSimulation", "SimForces", "SimHand", "probe_scene"]


class HandSimulation:
    """A hand simulation advanced to the wall clock (see the module docstring).

    Args:
        model: an ``MjModel`` of the hand (16 joints and PD actuators named as the joints).
        qpos0: initial joint angles ``(16,)`` (canonical order; default the model's).
        hook: optional ``hook(sim_time, data)`` called before every step (scripted objects).
        clock: time source in seconds (default ``time.monotonic``).
        max_lag: largest simulated time (s) one call catches up.
    """

    def __init__(self, model, qpos0=None, hook: Callable | None = None,
                 clock: Callable[[], float] = time.monotonic, max_lag: float = 0.1):
        import mujoco

        self.mujoco, self.model = mujoco, model
        self.data = mujoco.MjData(model)
        try:
            self._qadr = np.array([model.jnt_qposadr[model.joint(j).id] for j in JOINT_NAMES])
            self._act = np.array([model.actuator(j).id for j in JOINT_NAMES])
        except KeyError as e:
            raise ValueError(f"model: expected the hand's joints and actuators ({e})") from None
        if qpos0 is not None:
            q = np.asarray(qpos0, dtype=np.float64)
            if q.shape != (16,):
                raise ValueError(f"qpos0: expected shape (16,), got {q.shape}")
            self.data.qpos[self._qadr] = q
            self.data.ctrl[self._act] = q
        if not (max_lag > 0 and math.isfinite(max_lag)):
            raise ValueError(f"max_lag: expected a positive number of seconds, got {max_lag}")
        self.hook, self.clock, self.max_lag = hook, clock, float(max_lag)
        self.dt = float(model.opt.timestep)
        self.lock = threading.RLock()
        self.steps = self.dropped_steps = 0
        if self.hook is not None:
            self.hook(0.0, self.data)
        mujoco.mj_forward(model, self.data)
        self._start = clock()

    @property
    def sim_time(self) -> float:
        return self.steps * self.dt

    def advance(self) -> int:
        """Step to the clock (at most ``max_lag`` of simulated time); returns steps taken."""
        with self.lock:
            due = int((self.clock() - self._start) / self.dt) - self.steps - self.dropped_steps
            cap = max(1, int(self.max_lag / self.dt))
            if due > cap:
                self.dropped_steps += due - cap
                due = cap
            for _ in range(max(0, due)):
                if self.hook is not None:
                    self.hook(self.sim_time, self.data)
                self.mujoco.mj_step(self.model, self.data)
                self.steps += 1
            if due > 0:
                self.mujoco.mj_forward(self.model, self.data)  # sensors describe the new state
            return max(0, due)

    def joints(self) -> tuple[np.ndarray, np.ndarray]:
        """``(q, tau)`` ``(16,)`` each: joint angles (rad) and actuator torques (N·m)."""
        with self.lock:
            return self.data.qpos[self._qadr].copy(), self.data.actuator_force[self._act].copy()

    def set_targets(self, q_target) -> None:
        q = np.asarray(q_target, dtype=np.float64)
        if q.shape != (16,) or not np.all(np.isfinite(q)):
            raise ValueError(f"q_target: expected 16 finite joint targets (rad), got shape {q.shape}")
        with self.lock:
            self.data.ctrl[self._act] = q


class SimForces(ForceSource):
    """Sensor-frame taxel forces ``(T, 3)`` from the simulation's contact sensors."""

    def __init__(self, sim: HandSimulation, normal_only: bool = False, layout: Layout | None = None):
        self.sim = sim
        self.layout = Layout.allegro_right() if layout is None else layout
        self.reader = SimCoP(sim.model, normal_only=normal_only)
        unknown = [m for m in self.reader.modules if m not in self.layout.names]
        if unknown:
            raise ValueError(f"sim: modules {unknown} are not in the layout")
        self.last_contact = None

    def forces(self, index: int, t: float) -> np.ndarray:
        with self.sim.lock:
            self.sim.advance()
            contact = self.reader.from_data(self.sim.data)
        self.last_contact = contact
        taxels = self.reader.taxels(contact)
        out = np.zeros((self.layout.num_taxels, 3))
        for m, f in taxels.items():
            out[self.layout.slice(m)] = f.numpy()
        return out


class SimHand(Hand):
    """The emulated hand: the simulation's joints, commanded through its PD actuators."""

    def __init__(self, sim: HandSimulation):
        self.sim = sim

    def read(self) -> HandState:
        with self.sim.lock:
            self.sim.advance()
            q, tau = self.sim.joints()
        return HandState(q, tau, time.monotonic())

    def command(self, q_target) -> None:
        self.sim.set_targets(q_target)


def probe_scene(module: str = "index_tip", u: float = 0.0, v: float = 0.0,
                force: Callable[[float], float] | float = 1.0, qpos=None, **sim_kwargs) -> HandSimulation:
    """The hand (gravity off, stiff PD hold at ``qpos``, default ``HOLD_POSE``) with the probe
    of :mod:`copskin.sim.probe` aimed at ``(u, v)`` of ``module``, pushing with ``force`` N
    (a constant or a function of simulation time)."""
    model = compile_model(probe_spec())
    q = HOLD_POSE if qpos is None else np.asarray(qpos, dtype=np.float64)
    (p,) = plan_presses(model, [(module, u, v, 1.0)], q)
    pid = model.body("probe").id
    model.body_pos[pid], model.body_quat[pid] = p.pos, p.quat
    aid = model.actuator("probe/force").id
    f = force if callable(force) else (lambda _t, c=float(force): c)

    def hook(t, data):
        data.ctrl[aid] = f(t)

    return HandSimulation(model, qpos0=q, hook=hook, **sim_kwargs)
