"""Probe plans for actuator identification: steps, slow ramps and chirps, per joint.

A plan is a table of joint targets over time that a real hand plays back (position targets
through its own PD controller with the gains ``kp``, ``kv`` the plan names) and that the
simulator replays. Every probe is one *segment* of the plan:

    [start, body_start)   hold every joint at its rest target (the joint settles)
    [body_start, end)     the probe signal on the segment's joint(s); every other joint holds

The probe signals, with ``r`` the joint's rest target, ``s = ±1`` the side of the range with
more room, ``τ = t − body_start`` and ``T`` the body's duration:

* ``step``:  ``r + s·A_step`` for ``τ < T/2``, then ``r``  (``T = 2·step_hold``);
* ``ramp``:  ``r + s·A_ramp·(1 − |1 − 2τ/T|)`` (up, then down; slope ``ramp_rate`` rad/s, so
  ``T = 2·A_ramp/ramp_rate``);
* ``chirp``: ``r + A_chirp·w(τ)·sin(2π(f0 τ + (f1 − f0) τ²/(2T)))``: a sine whose frequency
  rises linearly from ``f0`` to ``f1`` Hz, under a raised-cosine taper ``w`` over the first and
  last 10 % of the body so the target starts and ends at rest.

Amplitudes are reduced, per joint, so every target stays inside the joint range shrunk by
``margin`` (rad). With ``parallel_fingers`` the k-th joint of every probed finger runs the same
probe at the same time (the fingers are separate chains on a fixed palm, so they do not move
each other); otherwise one joint at a time. ``kinds`` lists the probes of each joint in order and
may repeat one (the default runs step, ramp, chirp, step, chirp). The plan starts at rest and
ends with a hold.
Times in s, angles in rad, joints in the canonical order (``copskin.robot.hand_data``).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields
from typing import Sequence

import numpy as np

from copskin.robot.hand_data import FINGERS, JOINT_LIMITS, JOINT_NAMES

__all__ = ["ProbeConfig", "Segment", "ProbePlan", "make_plan", "resolve_joints", "rest_pose", "PROBE_KINDS",
           "DEFAULT_KINDS"]

PROBE_KINDS = ("step", "ramp", "chirp")

#: the default probes per joint, in order: the slow ramp once (friction), the step and the chirp
#: twice. Chosen with the Cramér-Rao bound of the 12 index-finger parameters over hidden draws
#: 1-6 (``benchmarks/sysid_methods.py --crb``, docs/sysid.md §1): the stiffness of the light joints
#: is told apart from their damping only by the motion's inertial and torque-limited parts, which
#: the steps and chirps carry. With the 0.6 rad steps and 0.3 rad chirps the largest bound at
#: 1 mrad is 0.43-0.83 %; the plan before (``("step", "ramp", "chirp")``, 0.2 rad steps, 0.1 rad
#: chirps) had 1.7-2.5 %, and its fits 2-6 % worst errors.
DEFAULT_KINDS = ("step", "ramp", "chirp", "step", "chirp")


def resolve_joints(joints) -> tuple[str, ...]:
    """Joint names from names and/or finger names (``"index"`` → ``index_0..3``), in canonical
    order; ``None`` or ``"all"`` → all 16. Raises ``ValueError`` on unknown names."""
    if joints is None or joints == "all":
        return JOINT_NAMES
    if isinstance(joints, str):
        joints = [j.strip() for j in joints.split(",") if j.strip()]
    want = set()
    for j in joints:
        if j in FINGERS:
            want.update(f"{j}_{k}" for k in range(4))
        elif j in JOINT_NAMES:
            want.add(j)
        else:
            raise ValueError(f"joints: unknown joint or finger {j!r}; expected names from {JOINT_NAMES} or {FINGERS}")
    if not want:
        raise ValueError("joints: expected at least one joint")
    return tuple(j for j in JOINT_NAMES if j in want)


def rest_pose(rest=None) -> np.ndarray:
    """The ``(16,)`` rest targets: ``rest`` if given, else the centre of every joint range."""
    if rest is None:
        return np.array([0.5 * (JOINT_LIMITS[j][0] + JOINT_LIMITS[j][1]) for j in JOINT_NAMES])
    r = np.asarray(rest, dtype=np.float64)
    if r.shape != (16,) or not np.isfinite(r).all():
        raise ValueError(f"rest: expected 16 finite joint angles (rad), got shape {r.shape}")
    return r


class DictConfig:
    """Mixin for dataclass configs: ``to_dict`` (tuples as lists, YAML-ready) and a strict
    ``from_dict`` that names unknown fields."""

    def to_dict(self) -> dict:
        d = asdict(self)
        for k, v in d.items():
            if isinstance(v, tuple):
                d[k] = list(v)
        return d

    @classmethod
    def from_dict(cls, d: dict):
        bad = set(d) - {f.name for f in fields(cls)}
        if bad:
            raise ValueError(f"{cls.__name__}: unknown field(s) {sorted(bad)}")
        return cls(**d)


@dataclass
class ProbeConfig(DictConfig):
    """Settings of :func:`make_plan` (angles rad, times s, rates Hz)."""

    joints: Sequence[str] | str | None = None
    kinds: Sequence[str] = DEFAULT_KINDS
    rate: float = 200.0
    settle: float = 0.5
    step_amplitude: float = 0.6
    step_hold: float = 0.6
    ramp_amplitude: float = 0.3
    ramp_rate: float = 0.3
    chirp_amplitude: float = 0.3
    chirp_f0: float = 0.5
    chirp_f1: float = 4.0
    chirp_duration: float = 3.0
    margin: float = 0.05
    parallel_fingers: bool = True
    rest: Sequence[float] | None = None
    kp: float = 3.0
    kv: float = 0.1

    def __post_init__(self):
        if not isinstance(self.kinds, str):  # one type, whether given as a list (YAML) or a tuple
            self.kinds = tuple(self.kinds)

    def validate(self) -> None:
        resolve_joints(self.joints)
        rest_pose(self.rest)
        bad = [k for k in self.kinds if k not in PROBE_KINDS]
        if bad or not self.kinds:
            raise ValueError(f"kinds: expected a non-empty subset of {PROBE_KINDS}, got {list(self.kinds)}")
        for name in ("rate", "step_hold", "ramp_rate", "chirp_duration", "kp"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name}: expected a positive number, got {v}")
        for name in ("settle", "step_amplitude", "ramp_amplitude", "chirp_amplitude", "margin", "kv", "chirp_f0"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{name}: expected a number >= 0, got {v}")
        if not (self.chirp_f1 > self.chirp_f0):
            raise ValueError(f"chirp_f1: expected a frequency above chirp_f0={self.chirp_f0}, got {self.chirp_f1}")
        if self.chirp_f1 > 0.25 * self.rate:
            raise ValueError(f"chirp_f1: expected at most rate/4 = {0.25 * self.rate} Hz, got {self.chirp_f1}")



@dataclass(frozen=True)
class Segment:
    """One probe: ``kind``, the probed ``joints``, and its times (s, plan clock)."""

    kind: str
    joints: tuple[str, ...]
    start: float
    body_start: float
    end: float

    def to_dict(self) -> dict:
        return {"kind": self.kind, "joints": list(self.joints), "start": self.start,
                "body_start": self.body_start, "end": self.end}

    @classmethod
    def from_dict(cls, d: dict) -> "Segment":
        try:
            return cls(str(d["kind"]), tuple(str(j) for j in d["joints"]), float(d["start"]),
                       float(d["body_start"]), float(d["end"]))
        except (KeyError, TypeError) as exc:
            raise ValueError(f"probe_segments: expected kind, joints, start, body_start, end; got {d!r}") from exc


@dataclass
class ProbePlan:
    """``time (N,)`` s from 0, ``q_target (N, 16)`` rad, the ``segments`` and the config."""

    time: np.ndarray
    q_target: np.ndarray
    segments: list[Segment]
    config: ProbeConfig = field(default_factory=ProbeConfig)

    @property
    def duration(self) -> float:
        return float(self.time[-1] - self.time[0])


def _signal(kind: str, tau: np.ndarray, cfg: ProbeConfig, room_up: float, room_down: float) -> np.ndarray:
    """Offsets from rest for one joint (rad), given the room above and below its rest target."""
    side, room = (1.0, room_up) if room_up >= room_down else (-1.0, room_down)
    if kind == "step":
        a = min(cfg.step_amplitude, room)
        return np.where(tau < cfg.step_hold, side * a, 0.0)
    if kind == "ramp":
        a = min(cfg.ramp_amplitude, room)
        T = 2.0 * cfg.ramp_amplitude / cfg.ramp_rate
        return side * a * (1.0 - np.abs(1.0 - 2.0 * tau / T))
    T = cfg.chirp_duration
    a = min(cfg.chirp_amplitude, room_up, room_down)
    phase = 2 * np.pi * (cfg.chirp_f0 * tau + (cfg.chirp_f1 - cfg.chirp_f0) * tau ** 2 / (2 * T))
    edge = 0.1 * T
    w = np.ones_like(tau)
    lo, hi = tau < edge, tau > T - edge
    w[lo] = 0.5 - 0.5 * np.cos(np.pi * tau[lo] / edge)
    w[hi] = 0.5 - 0.5 * np.cos(np.pi * (T - tau[hi]) / edge)
    return a * w * np.sin(phase)


def _body_duration(kind: str, cfg: ProbeConfig) -> float:
    if kind == "step":
        return 2.0 * cfg.step_hold
    if kind == "ramp":
        return 2.0 * cfg.ramp_amplitude / cfg.ramp_rate
    return cfg.chirp_duration


def make_plan(config: ProbeConfig | None = None, **overrides) -> ProbePlan:
    """Build the probe plan of ``config`` (fields overridable by keyword); see the module doc."""
    cfg = ProbeConfig(**{**(config or ProbeConfig()).to_dict(), **overrides})
    cfg.validate()
    joints = resolve_joints(cfg.joints)
    rest = rest_pose(cfg.rest)
    lo = np.array([JOINT_LIMITS[j][0] for j in JOINT_NAMES]) + cfg.margin
    hi = np.array([JOINT_LIMITS[j][1] for j in JOINT_NAMES]) - cfg.margin
    bad = [j for i, j in enumerate(JOINT_NAMES) if not (lo[i] <= rest[i] <= hi[i])]
    if bad:
        raise ValueError(f"rest: targets of {bad} are outside their joint range shrunk by margin={cfg.margin} rad")
    if cfg.parallel_fingers:
        groups = [tuple(j for j in joints if j.endswith(f"_{k}")) for k in range(4)]
        groups = [g for g in groups if g]
    else:
        groups = [(j,) for j in joints]
    dt = 1.0 / cfg.rate
    segments, t = [], 0.0
    for g in groups:
        for kind in cfg.kinds:
            body = _body_duration(kind, cfg)
            segments.append(Segment(kind, g, t, t + cfg.settle, t + cfg.settle + body))
            t = segments[-1].end
    total = t + cfg.settle
    n = int(math.floor(total / dt + 1e-9)) + 1
    time = np.arange(n) * dt
    q = np.tile(rest, (n, 1))
    for s in segments:
        rows = (time >= s.body_start - 1e-12) & (time < s.end - 1e-12)
        tau = time[rows] - s.body_start
        for j in s.joints:
            i = JOINT_NAMES.index(j)
            q[rows, i] = rest[i] + _signal(s.kind, tau, cfg, hi[i] - rest[i], rest[i] - lo[i])
    return ProbePlan(time=time, q_target=q, segments=segments, config=cfg)
