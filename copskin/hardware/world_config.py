"""``real.yaml``: how the emulator's world differs from the training simulator.

The emulated "real" hand (:mod:`.world`) starts every evaluation trial from the simulator
trial's own state and model (same seed, same ball, same Table 7 draws of masses, frictions,
tilt and offsets), and is reached only the way a real hand is reached: raw counts over the
XELA WebSocket, joint angles and targets through a :class:`~.hand.Hand`. This file says what
differs from the simulator, each the gap the paper names:

* ``skin`` — the taxel response physics: ``response: elastic`` spreads the simulated contact
  force over the taxels with the elastic-layer model of
  :mod:`copskin.calibration.response` (Boussinesq half-space kernel integrated over each
  taxel's sensing element; not the ``cop_to_taxels`` map the policy was trained against) or
  ``mapping`` (``cop_to_taxels``, the simulator's own); ``normal_only`` (the simulator keeps
  only the normal force; a real skin also feels shear); per-taxel rotations turned by
  ``rotation_deg`` about random axes, gains ``700 · U(1 ± gain_spread)`` counts/N, offsets
  ``32768 + idle_z_counts (z only) + U(±offset_spread)``; per-axis Gaussian ``noise_counts``;
  a fraction ``dead_fraction`` of dead taxels (every axis reads ``0``); temperature drift
  ``T(t) = temp_start_k + temp_rise_k (1 − exp(−t / temp_tau_s))`` (K) with per-taxel, per-axis
  coefficients ``N(0, temp_coeff_counts_per_k)`` counts/K, so the counts move by
  ``coeff · (T(t) − temp_start_k)``;
* ``stream`` — ``rate_hz`` frames per second, each sent ``U(0, jitter_s)`` late
  (``jitter_s < 1 / rate_hz``: frames never reorder), reporting the skin as it was
  ``delay_s`` earlier (the sensor's own latency, invisible to the client);
* ``actuators`` — the hand's PD stiffness ``kp``, damping ``kv``, passive joint damping and
  Coulomb friction loss, as factors on ``base``: ``"nominal"`` (the task's nominal actuator
  model — a real hand does not change per trial) or ``"trial"`` (the simulator trial's Table 7
  draw); a ``command_delay_s`` between a command and the servo's new target;
* ``joints`` — joint angles read ``delay_s`` late with Gaussian ``noise_rad``.

:meth:`WorldConfig.ideal` is the world with no gap (``mapping``, normal only, nominal skin
parameters, no noise, dead taxels, drift, jitter or delays, the trial's actuators): through
it, the deployment stack sees what the simulator's policy saw, without the simulator's Table 7
observation noise and delays. Seeds: ``seed`` draws the skin's parameters (one skin for the
whole evaluation) and, offset by the trial, every noise sequence.

Files: ``format: copskin.world/1``; unknown keys are refused naming the key; every number is
checked (:meth:`WorldConfig.validate`); saved atomically. The default world is
``copskin/hardware/data/real.yaml`` (:func:`default_world_path`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from copskin.io.configs import config_from_dict, config_to_dict
from copskin.io.files import atomic_write_text

__all__ = ["SkinWorld", "StreamWorld", "ActuatorWorld", "JointWorld", "WorldConfig", "default_world_path",
           "FORMAT", "RESPONSES"]

FORMAT = "copskin.world/1"
RESPONSES = ("elastic", "mapping")


def _finite(owner: str, name: str, v, lo: float | None = 0.0, hi: float | None = None, strict: bool = False) -> None:
    ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
    if ok and lo is not None:
        ok = v > lo if strict else v >= lo
    if ok and hi is not None:
        ok = v < hi
    if not ok:
        rng = (f"{'>' if strict else '>='} {lo:g}" if lo is not None else "finite") + (
            f" and < {hi:g}" if hi is not None else "")
        raise ValueError(f"{owner}.{name}: expected a number {rng}, got {v!r}")


@dataclass
class SkinWorld:
    """The skin's response and defects (module docstring)."""

    response: str = "elastic"
    normal_only: bool = False
    elastic_depth_per_pitch: float = 1.25     # ElasticLayer.depth_per_pitch
    elastic_contact_radius: float = 1.5e-3    # m
    elastic_quad: int = 2                     # quadrature points per element side
    rotation_deg: float = 8.0
    gain_spread: float = 0.2
    offset_spread: float = 1500.0             # counts, per axis
    idle_z_counts: float = 3800.0             # a real idle skin's z sits near 36 600 counts
    noise_counts: float = 3.5                 # per axis (≈ 5 mN at 700 counts/N)
    dead_fraction: float = 0.01
    temp_start_k: float = 303.0
    temp_rise_k: float = 2.0
    temp_tau_s: float = 60.0
    temp_coeff_counts_per_k: float = 5.0

    def validate(self, owner: str = "skin") -> None:
        if self.response not in RESPONSES:
            raise ValueError(f"{owner}.response: expected one of {RESPONSES}, got {self.response!r}")
        if not isinstance(self.normal_only, bool):
            raise ValueError(f"{owner}.normal_only: expected true or false, got {self.normal_only!r}")
        _finite(owner, "elastic_depth_per_pitch", self.elastic_depth_per_pitch, strict=True)
        _finite(owner, "elastic_contact_radius", self.elastic_contact_radius)
        if not (isinstance(self.elastic_quad, int) and not isinstance(self.elastic_quad, bool)
                and self.elastic_quad >= 1):
            raise ValueError(f"{owner}.elastic_quad: expected an integer >= 1, got {self.elastic_quad!r}")
        _finite(owner, "rotation_deg", self.rotation_deg, hi=90.0)
        _finite(owner, "gain_spread", self.gain_spread, hi=1.0)
        _finite(owner, "offset_spread", self.offset_spread, hi=20000.0)
        _finite(owner, "idle_z_counts", self.idle_z_counts, lo=-20000.0, hi=20000.0)
        _finite(owner, "noise_counts", self.noise_counts)
        _finite(owner, "dead_fraction", self.dead_fraction, hi=1.0)
        _finite(owner, "temp_start_k", self.temp_start_k, strict=True)
        _finite(owner, "temp_rise_k", self.temp_rise_k, lo=None)
        _finite(owner, "temp_tau_s", self.temp_tau_s, strict=True)
        _finite(owner, "temp_coeff_counts_per_k", self.temp_coeff_counts_per_k)

    def temperature(self, t: float) -> float:
        """``T(t)`` (K) at ``t`` seconds into the trial."""
        return self.temp_start_k + self.temp_rise_k * (1.0 - math.exp(-max(t, 0.0) / self.temp_tau_s))


@dataclass
class StreamWorld:
    """The XELA stream: rate, send jitter and the sensor's latency."""

    rate_hz: float = 100.0
    jitter_s: float = 0.002
    delay_s: float = 0.02

    def validate(self, owner: str = "stream") -> None:
        _finite(owner, "rate_hz", self.rate_hz, strict=True)
        _finite(owner, "jitter_s", self.jitter_s, hi=1.0 / self.rate_hz)
        _finite(owner, "delay_s", self.delay_s, hi=1.0)


@dataclass
class ActuatorWorld:
    """The hand's servos relative to ``base`` (``"nominal"`` or ``"trial"``), and its command delay."""

    base: str = "nominal"
    kp_scale: float = 0.85
    kv_scale: float = 1.3
    damping_scale: float = 1.5
    frictionloss_scale: float = 2.0
    command_delay_s: float = 0.01

    def validate(self, owner: str = "actuators") -> None:
        if self.base not in ("nominal", "trial"):
            raise ValueError(f"{owner}.base: expected 'nominal' or 'trial', got {self.base!r}")
        for k in ("kp_scale", "kv_scale"):
            _finite(owner, k, getattr(self, k), strict=True)
        for k in ("damping_scale", "frictionloss_scale"):
            _finite(owner, k, getattr(self, k))
        _finite(owner, "command_delay_s", self.command_delay_s, hi=1.0)


@dataclass
class JointWorld:
    """Joint-angle readings: latency and noise."""

    delay_s: float = 0.01
    noise_rad: float = 0.002

    def validate(self, owner: str = "joints") -> None:
        _finite(owner, "delay_s", self.delay_s, hi=1.0)
        _finite(owner, "noise_rad", self.noise_rad, hi=1.0)


@dataclass
class WorldConfig:
    """The emulated world (module docstring)."""

    name: str = "real"
    seed: int = 0
    skin: SkinWorld = field(default_factory=SkinWorld)
    stream: StreamWorld = field(default_factory=StreamWorld)
    actuators: ActuatorWorld = field(default_factory=ActuatorWorld)
    joints: JointWorld = field(default_factory=JointWorld)

    @classmethod
    def ideal(cls) -> "WorldConfig":
        """No gap (module docstring): the simulator's response, a nominal noiseless skin, the
        trial's actuators, no delays."""
        return cls(name="ideal", skin=SkinWorld(response="mapping", normal_only=True, rotation_deg=0.0,
                                                gain_spread=0.0, offset_spread=0.0, idle_z_counts=0.0,
                                                noise_counts=0.0, dead_fraction=0.0, temp_rise_k=0.0,
                                                temp_coeff_counts_per_k=0.0),
                   stream=StreamWorld(rate_hz=100.0, jitter_s=0.0, delay_s=0.0),
                   actuators=ActuatorWorld(base="trial", kp_scale=1.0, kv_scale=1.0, damping_scale=1.0,
                                           frictionloss_scale=1.0, command_delay_s=0.0),
                   joints=JointWorld(delay_s=0.0, noise_rad=0.0))

    def validate(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"name: expected a non-empty string, got {self.name!r}")
        if not (isinstance(self.seed, int) and not isinstance(self.seed, bool)):
            raise ValueError(f"seed: expected an integer, got {self.seed!r}")
        for part in ("skin", "stream", "actuators", "joints"):
            getattr(self, part).validate(part)

    # files --------------------------------------------------------------------------------
    def to_dict(self) -> dict:
        return {"format": FORMAT, **config_to_dict(self)}

    @classmethod
    def from_dict(cls, d) -> "WorldConfig":
        """Inverse of :meth:`to_dict`; missing keys take the defaults of :class:`WorldConfig`
        (the default ``real`` world), unknown ones raise naming the key."""
        if not isinstance(d, dict):
            raise ValueError(f"expected a YAML mapping with format {FORMAT!r}, got {type(d).__name__}")
        d = dict(d)
        fmt = d.pop("format", None)
        if fmt != FORMAT:
            raise ValueError(f"format: expected {FORMAT!r}, got {fmt!r}")
        parts = {"skin": SkinWorld, "stream": StreamWorld, "actuators": ActuatorWorld, "joints": JointWorld}
        for k, sub in parts.items():
            if k in d:
                if not isinstance(d[k], dict):
                    raise ValueError(f"{k}: expected a mapping, got {d[k]!r}")
                try:
                    d[k] = config_from_dict(sub, d[k])
                except ValueError as e:  # "SkinWorld: unknown field(s) [...]"
                    raise ValueError(f"{k}: {str(e).split(': ', 1)[-1]}") from None
        try:
            cfg = config_from_dict(cls, d)
        except ValueError as e:
            raise ValueError(str(e).replace("WorldConfig: ", "")) from None
        cfg.validate()
        return cfg

    def save(self, path) -> Path:
        import yaml

        self.validate()
        atomic_write_text(path, yaml.safe_dump(self.to_dict(), sort_keys=False))
        return Path(path)

    @classmethod
    def load(cls, path) -> "WorldConfig":
        import yaml

        try:
            d = yaml.safe_load(Path(path).read_text())
        except yaml.YAMLError as e:
            raise ValueError(f"not valid YAML ({e})") from None
        return cls.from_dict(d)


def default_world_path() -> Path:
    """The shipped default world, ``copskin/hardware/data/real.yaml``."""
    return Path(__file__).parent / "data" / "real.yaml"
