"""The hand interface, and the safety layer every command passes through.

:class:`Hand` is the abstract 16-DOF hand in the canonical joint order (``index_0..3,
middle_0..3, ring_0..3, thumb_0..3``; radians, newton-metres, seconds):
``read() → HandState`` and ``command(q_target)``.

**Extension point for real drivers.** A driver (Allegro over CAN, a ROS 2 bridge, ...)
subclasses :class:`Hand` and implements ``read`` (newest joint angles and torques with the
``time.monotonic()`` of their arrival) and ``command`` (send joint targets; the driver runs
its own PD loop), reordering its joints to the canonical order itself. The emulated hand is
:class:`copskin.hardware.sim.SimHand` (the MuJoCo simulation that also drives the emulated
XELA stream); :class:`IdealHand` is a first-order stand-in for tests and dry runs.

:class:`SafetyLayer` filters every target, in this order:

1. a target that is not finite, or joint/tactile data older than ``max_age`` (the watchdog),
   → *hold*: the previous target is sent again (the hand keeps its position) and a warning
   is logged once per episode;
2. clamp to the joint limits ``[lower, upper]``;
3. limit the change per step: ``|target − previous| ≤ max_step``;
4. cap the PD torque ``kp (target − q)`` at ``torque_caps`` (a target within
   ``q ± cap / kp``); this may undo part of step 3, but only toward ``q``, which lowers torque;
5. clamp to the joint limits again (limits win over everything).

Defaults come from ``reference/hardware.md`` §1: joint limits of the Allegro v4 and torque caps
derived from the driver's PWM limits (roll 0.31, proximal 0.56, middle 0.38, distal 0.24 N·m;
thumb 0.44, 0.34, 0.23, 0.23 N·m).
"""

from __future__ import annotations

import abc
import logging
import time
from dataclasses import dataclass, field

import numpy as np

from .recorder import JOINT_NAMES

__all__ = ["Hand", "HandState", "IdealHand", "SafetyConfig", "SafetyLayer", "JOINT_LOWER", "JOINT_UPPER",
           "TORQUE_CAPS", "JOINT_NAMES"]

log = logging.getLogger(__name__)

_FINGER_LIMITS = ((-0.47, 0.47), (-0.196, 1.61), (-0.174, 1.709), (-0.227, 1.618))
_THUMB_LIMITS = ((0.263, 1.396), (-0.105, 1.163), (-0.189, 1.644), (-0.162, 1.719))
JOINT_LOWER = np.array([lo for lo, _ in _FINGER_LIMITS * 3 + _THUMB_LIMITS])
JOINT_UPPER = np.array([hi for _, hi in _FINGER_LIMITS * 3 + _THUMB_LIMITS])
TORQUE_CAPS = np.array([0.31, 0.56, 0.38, 0.24] * 3 + [0.44, 0.34, 0.23, 0.23])  # N·m
NUM_JOINTS = 16


@dataclass(frozen=True)
class HandState:
    """``q (16,)`` rad, ``tau (16,)`` N·m, canonical order; ``time`` monotonic s of arrival."""

    q: np.ndarray
    tau: np.ndarray
    time: float

    def age(self, now: float | None = None) -> float:
        return (time.monotonic() if now is None else now) - self.time


class Hand(abc.ABC):
    """A 16-DOF hand (see the module docstring for the driver contract)."""

    joint_names: tuple[str, ...] = JOINT_NAMES

    @abc.abstractmethod
    def read(self) -> HandState:
        """The newest joint angles and torques."""

    @abc.abstractmethod
    def command(self, q_target: np.ndarray) -> None:
        """Send joint targets ``(16,)`` rad (already made safe by a :class:`SafetyLayer`)."""

    def close(self) -> None:
        """Release the hardware (default: nothing to do)."""


class IdealHand(Hand):
    """First-order stand-in: ``q`` approaches the target with time constant ``tau_s`` as
    ``time.monotonic()`` advances; ``tau = kp (q_target − q)``. For tests and dry runs."""

    def __init__(self, q0=None, kp: float = 3.0, tau_s: float = 0.05):
        self.q = (np.clip(np.zeros(NUM_JOINTS), JOINT_LOWER, JOINT_UPPER) if q0 is None
                  else _vector(q0, "q0").copy())
        self.target, self.kp, self.tau_s = self.q.copy(), float(kp), float(tau_s)
        self._t = time.monotonic()
        self.commands = 0

    def _advance(self) -> None:
        now = time.monotonic()
        self.q = self.target + (self.q - self.target) * np.exp(-(now - self._t) / self.tau_s)
        self._t = now

    def read(self) -> HandState:
        self._advance()
        return HandState(self.q.copy(), self.kp * (self.target - self.q), self._t)

    def command(self, q_target) -> None:
        self._advance()
        self.target = _vector(q_target, "q_target").copy()
        self.commands += 1


def _vector(x, what: str) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64)
    if a.shape != (NUM_JOINTS,):
        raise ValueError(f"{what}: expected shape ({NUM_JOINTS},) in canonical joint order, got {a.shape}")
    return a


@dataclass
class SafetyConfig:
    """Limits of the safety layer; arrays are ``(16,)`` in canonical joint order.

    ``lower``, ``upper`` joint limits (rad); ``max_step`` largest target change per step
    (rad); ``torque_caps`` (N·m) and ``kp`` (N·m/rad, the PD stiffness the hand runs) bound
    the PD torque; ``max_age`` (s) the watchdog's largest joint or tactile data age.
    """

    lower: np.ndarray = field(default_factory=lambda: JOINT_LOWER.copy())
    upper: np.ndarray = field(default_factory=lambda: JOINT_UPPER.copy())
    max_step: float | np.ndarray = 0.05
    torque_caps: np.ndarray = field(default_factory=lambda: TORQUE_CAPS.copy())
    kp: float | np.ndarray = 3.0
    max_age: float = 0.1

    def __post_init__(self):
        self.lower, self.upper = _vector(self.lower, "lower"), _vector(self.upper, "upper")
        if not np.all(self.lower < self.upper):
            raise ValueError("lower, upper: expected lower < upper on every joint")
        self.max_step = np.broadcast_to(np.asarray(self.max_step, dtype=np.float64), (NUM_JOINTS,)).copy()
        self.kp = np.broadcast_to(np.asarray(self.kp, dtype=np.float64), (NUM_JOINTS,)).copy()
        self.torque_caps = _vector(self.torque_caps, "torque_caps")
        for what in ("max_step", "kp", "torque_caps"):
            v = getattr(self, what)
            if not np.all(np.isfinite(v) & (v > 0)):
                raise ValueError(f"{what}: expected positive finite values, got {v}")
        if not (self.max_age > 0 and np.isfinite(self.max_age)):
            raise ValueError(f"max_age: expected a positive number of seconds, got {self.max_age}")


class SafetyLayer:
    """The target filter of the module docstring; keeps counters of what it did.

    Counters: ``steps``, ``holds`` (watchdog or invalid target), ``invalid``,
    ``limited`` (joint-limit clamps), ``rate_limited``, ``torque_limited`` (joint-steps).
    """

    def __init__(self, config: SafetyConfig | None = None):
        self.config = SafetyConfig() if config is None else config
        self.previous: np.ndarray | None = None
        self.counters = dict(steps=0, holds=0, invalid=0, limited=0, rate_limited=0, torque_limited=0)
        self._holding = False

    def reset(self, q) -> np.ndarray:
        """Start from the measured angles ``q``: the first previous target is ``q`` clamped."""
        c = self.config
        self.previous = np.clip(_vector(q, "q"), c.lower, c.upper)
        self._holding = False
        return self.previous.copy()

    def filter(self, q_target, q, joint_age: float, tactile_age: float = 0.0) -> tuple[np.ndarray, bool]:
        """Safe target ``(16,)`` and whether this step held position."""
        c = self.config
        q = _vector(q, "q")
        target = _vector(q_target, "q_target")
        if self.previous is None:
            self.reset(q)
        self.counters["steps"] += 1
        stale = not (joint_age <= c.max_age and tactile_age <= c.max_age)
        invalid = not np.all(np.isfinite(target)) or not np.all(np.isfinite(q))
        if stale or invalid:
            self.counters["holds"] += 1
            self.counters["invalid"] += int(invalid)
            if not self._holding:
                log.warning("safety: holding position (%s)", "invalid target or joints" if invalid else
                            f"data too old: joints {joint_age:.3f} s, tactile {tactile_age:.3f} s > {c.max_age} s")
            self._holding = True
            return self.previous.copy(), True
        self._holding = False
        t = np.clip(target, c.lower, c.upper)
        self.counters["limited"] += int(np.count_nonzero(t != target))
        lo, hi = self.previous - c.max_step, self.previous + c.max_step
        s = np.clip(t, lo, hi)
        self.counters["rate_limited"] += int(np.count_nonzero(s != t))
        band = c.torque_caps / c.kp
        u = np.clip(s, q - band, q + band)
        self.counters["torque_limited"] += int(np.count_nonzero(u != s))
        u = np.clip(u, c.lower, c.upper)
        self.previous = u
        return u.copy(), False
