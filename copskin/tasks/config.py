"""Task configuration: the settings every task shares, saved as YAML next to a run's outputs.

Task-specific configs subclass :class:`TaskConfig` (``BalanceConfig``, ``InsertionConfig``).
:func:`config_to_dict` / :func:`config_from_dict` round-trip any nested dataclass config
through plain data; :meth:`TaskConfig.save` writes YAML atomically.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from dataclasses import dataclass, field
from pathlib import Path

from .actions import ActionConfig
from .observations import ObsConfig

__all__ = ["TaskConfig", "config_to_dict", "config_from_dict"]


@dataclass
class TaskConfig:
    """Shared task settings.

    num_envs: parallel environments; obs: the contact representation (``observation`` holds
    the rest of the observation settings); seed: seeds the task's torch.Generator;
    nthread: MuJoCo threads; timestep (s) × substeps = the control period (5 ms × 10 = 20 Hz);
    episode_s: episode cap (s), truncation (``time_outs``); kp, kv: nominal PD gains
    (N·m/rad, N·m·s/rad); kp_scale, kv_scale: per-episode multiplicative randomization
    ranges (paper Table 7: ×U(0.8, 1.2), ×U(0.7, 1.3)); randomize: False turns every
    randomization (gains, task terms, noise) off; reward_dt: multiply the weighted reward sum
    by the control period (False: weights multiply the terms per control step, as printed);
    max_qvel: |q̇| (rad/s, m/s) above which a simulation counts as diverged;
    reset_settle_s: physics time (s, targets held) a reset state runs before its episode starts;
    actuators: an ``actuators.yaml`` (``copskin sysid fit``), a folder of them or a list; the
    first identified for exactly ``kp``/``kv`` becomes the nominal actuator model (per-joint
    stiffness, damping, friction, armature), else ``$COPSKIN_ACTUATORS`` is searched, else the
    nominal model is used (paper_spec Decisions);
    backend: the physics backend, ``"batch"`` (``mujoco.batch`` on CPU threads) or ``"warp"``
    (MuJoCo Warp, ``copskin[warp]``); warp_device: the Warp device for ``"warp"`` (``""``: the
    first CUDA GPU, a clear error without one; ``"cpu"``: Warp's slow CPU device, for tests);
    warp_nconmax, warp_njmax: contacts and constraint rows MuJoCo Warp allocates per world (0:
    its own guess, 48 and 64 for balance, whose busiest world used 49 rows in 320 random-action
    steps); a world that overflows them is flagged diverged.
    """

    num_envs: int = 64
    obs: str = "cop"
    seed: int = 0
    nthread: int = 1
    timestep: float = 0.005
    substeps: int = 10
    episode_s: float = 10.0
    kp: float = 6.0
    kv: float = 0.15
    kp_scale: tuple[float, float] = (0.8, 1.2)
    kv_scale: tuple[float, float] = (0.7, 1.3)
    randomize: bool = True
    reward_dt: bool = False
    max_qvel: float = 200.0
    reset_settle_s: float = 0.0
    actuators: str | None = None
    backend: str = "batch"
    warp_device: str = ""
    warp_nconmax: int = 0
    warp_njmax: int = 0
    action: ActionConfig = field(default_factory=ActionConfig)
    observation: ObsConfig = field(default_factory=ObsConfig)

    @property
    def control_dt(self) -> float:
        return self.timestep * self.substeps

    def validate(self) -> None:
        if int(self.num_envs) < 1:
            raise ValueError(f"{type(self).__name__} num_envs: expected >= 1, got {self.num_envs}")
        if int(self.nthread) < 1:
            raise ValueError(f"{type(self).__name__} nthread: expected >= 1, got {self.nthread}")
        from copskin.sim.backend import BACKENDS

        if self.backend not in BACKENDS:
            raise ValueError(f"{type(self).__name__} backend: expected one of {BACKENDS}, got {self.backend!r}")
        for k in ("warp_nconmax", "warp_njmax"):
            if int(getattr(self, k)) < 0:
                raise ValueError(f"{type(self).__name__} {k}: expected 0 (MuJoCo Warp's default) or a positive "
                                 f"size per world, got {getattr(self, k)}")
        if not (self.timestep > 0 and math.isfinite(self.timestep)) or int(self.substeps) < 1:
            raise ValueError(f"{type(self).__name__} timestep/substeps: expected a positive step (s) and >= 1 "
                             f"substeps, got {self.timestep}, {self.substeps}")
        if not self.episode_s > 0:
            raise ValueError(f"{type(self).__name__} episode_s: expected a positive duration (s), got {self.episode_s}")
        if not (self.kp > 0 and self.kv >= 0):
            raise ValueError(f"{type(self).__name__} kp/kv: expected kp > 0 and kv >= 0, got {self.kp}, {self.kv}")
        for k in ("kp_scale", "kv_scale"):
            lo, hi = getattr(self, k)
            if not 0 < lo <= hi:
                raise ValueError(f"{type(self).__name__} {k}: expected 0 < lo <= hi, got {(lo, hi)}")
        self.observation.representation = self.obs
        if not self.randomize:
            self.observation.noise.enabled = False
        self.observation.validate()
        self.action.validate()

    def to_dict(self) -> dict:
        return config_to_dict(self)

    def save(self, path) -> Path:
        """Write the config as YAML (atomically); returns the path."""
        import yaml

        from copskin.tactile.geometry import atomic_write_text

        d = {"class": type(self).__name__, **self.to_dict()}
        atomic_write_text(path, yaml.safe_dump(d, sort_keys=False))
        return Path(path)

    @classmethod
    def load(cls, path):
        import yaml

        d = yaml.safe_load(Path(path).read_text())
        d.pop("class", None)
        return config_from_dict(cls, d)


def config_to_dict(cfg) -> dict:
    """A dataclass config as plain data (tuples become lists)."""
    def plain(v):
        if dataclasses.is_dataclass(v):
            return {f.name: plain(getattr(v, f.name)) for f in dataclasses.fields(v)}
        if isinstance(v, (tuple, list)):
            return [plain(x) for x in v]
        if isinstance(v, dict):
            return {k: plain(x) for k, x in v.items()}
        return v

    return plain(cfg)


def config_from_dict(cls, d: dict):
    """Inverse of :func:`config_to_dict` for dataclass ``cls``; unknown keys raise."""
    hints = typing.get_type_hints(cls)
    known = {f.name: f for f in dataclasses.fields(cls)}
    bad = set(d) - set(known)
    if bad:
        raise ValueError(f"{cls.__name__}: unknown field(s) {sorted(bad)}")
    kw = {}
    for k, v in d.items():
        t = hints.get(k)
        if isinstance(t, type) and dataclasses.is_dataclass(t) and isinstance(v, dict):
            kw[k] = config_from_dict(t, v)
        elif isinstance(v, list) and isinstance(getattr(cls, k, None) if k in cls.__dict__ else None, tuple):
            kw[k] = tuple(v)
        elif isinstance(v, list) and typing.get_origin(t) is tuple:
            kw[k] = tuple(v)
        else:
            kw[k] = v
    return cls(**kw)
