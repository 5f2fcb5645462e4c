"""Task configuration: the settings every task shares, saved as YAML next to a run's outputs.

Task-specific configs subclass :class:`TaskConfig` (``BalanceConfig``, ``InsertionConfig``);
each holds two tables, as mjlab / IsaacLab manager-based tasks declare them:

* ``rewards``: one :class:`RewardTermCfg` (signed weight, kernel scale) per term, the field
  name being the term's name, in the paper's Table 6 order (``None`` for a task whose
  :meth:`~copskin.tasks.base.Task.reward_terms` computes its own list);
* ``randomization``: a :class:`Randomization` subclass, one field per Table 7 row (a pair
  ``(lo, hi)``: ``U(lo, hi)``; a number ``a``: an offset ``+U(−a, a)``; ``kp_scale`` /
  ``kv_scale``: factors ``×U(lo, hi)`` on the nominal gains). Observation noise and delays
  (Table 7's general part) are :class:`~copskin.tasks.observations.ObsConfig`'s.

:func:`apply_overrides` is the one override mechanism (``tasks.make(**overrides)``,
``copskin train --set``, :meth:`TaskConfig.load`): dotted keys (``rewards.goal_distance.weight``,
``randomization.ball_mass``, ``observation.noise.enabled``) go through
:func:`copskin.io.configs.set_dotted`; a plain key is a field of the config, else of its
``observation`` part, else a row of its ``randomization`` table (``ball_mass=(0.1, 0.1)`` is
``randomization.ball_mass=(0.1, 0.1)``). :meth:`TaskConfig.save` writes YAML atomically.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path

from copskin.io.configs import config_from_dict, config_to_dict, set_dotted
from copskin.io.files import atomic_write_text
from copskin.sim.backend import BACKENDS

from .actions import ActionConfig
from .noise import NoiseConfig
from .observations import ObsConfig

__all__ = ["TaskConfig", "RewardTermCfg", "Randomization", "reward_term", "reward_rows", "apply_overrides",
           "config_to_dict", "config_from_dict"]


@dataclass
class RewardTermCfg:
    """One row of a reward table: ``weight · term(scale)`` is added to the reward.

    weight: signed (penalties negative; the paper's table prints their magnitudes);
    scale: the term's kernel scale or threshold in its own units (e.g. the 0.05 m of
    ``exp(−d / 0.05)``), ``None`` for a term without one (an indicator).
    """

    weight: float
    scale: float | None = None


def reward_term(weight: float, scale: float | None = None):
    """A dataclass field defaulting to ``RewardTermCfg(weight, scale)`` (for reward tables)."""
    return field(default_factory=lambda: RewardTermCfg(float(weight), None if scale is None else float(scale)))


def _check_row(where: str, row: RewardTermCfg, default: RewardTermCfg) -> None:
    """A row keeps its default's kind of scale: none (an indicator), a threshold (default 0:
    ``>= 0``) or a kernel scale (default > 0: ``> 0``, it divides); the weight is finite."""
    if not math.isfinite(row.weight):
        raise ValueError(f"{where}.weight: expected a finite number, got {row.weight}")
    if default.scale is None:
        if row.scale is not None:
            raise ValueError(f"{where}.scale: this term has no scale (it is an indicator), got {row.scale}")
        return
    kernel = default.scale > 0
    if row.scale is None or not math.isfinite(row.scale) or not (row.scale > 0 if kernel else row.scale >= 0):
        raise ValueError(f"{where}.scale: expected a finite {'kernel scale > 0' if kernel else 'threshold >= 0'}, "
                         f"got {row.scale}")


def reward_rows(table) -> list[tuple[str, RewardTermCfg]]:
    """``[(name, row), ...]`` of a reward table dataclass, in its declared (Table 6) order."""
    return [(f.name, getattr(table, f.name)) for f in dataclasses.fields(table)]


@dataclass
class Randomization:
    """Table 7's general rows shared by every task: per-episode, per-joint factors on the
    nominal PD gains, ``kp ← kp · U(*kp_scale)``, ``kv ← kv · U(*kv_scale)`` (paper:
    ×U(0.8, 1.2), ×U(0.7, 1.3)). Tasks subclass it with their own rows (module docstring)."""

    kp_scale: tuple[float, float] = (0.8, 1.2)
    kv_scale: tuple[float, float] = (0.7, 1.3)

    def validate(self, owner: str = "TaskConfig") -> None:
        for k in ("kp_scale", "kv_scale"):
            lo, hi = getattr(self, k)
            if not 0 < lo <= hi:
                raise ValueError(f"{owner} randomization.{k}: expected 0 < lo <= hi, got {(lo, hi)}")


@dataclass
class TaskConfig:
    """Shared task settings.

    num_envs: parallel environments; obs: the contact representation (``observation`` holds
    the rest of the observation settings); seed: seeds the task's torch.Generator;
    nthread: MuJoCo threads; timestep (s) × substeps = the control period (5 ms × 10 = 20 Hz);
    episode_s: episode cap (s), truncation (``time_outs``); kp, kv: nominal PD gains
    (N·m/rad, N·m·s/rad); randomization: the Table 7 table (:class:`Randomization`: here
    the gain factors; a task's subclass adds its rows); rewards: the Table 6 table (a task's
    dataclass of :class:`RewardTermCfg`, ``None`` here); randomize: False turns every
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
    randomization: Randomization = field(default_factory=Randomization)
    rewards: object = None

    @property
    def control_dt(self) -> float:
        return self.timestep * self.substeps

    def validate(self) -> None:
        if int(self.num_envs) < 1:
            raise ValueError(f"{type(self).__name__} num_envs: expected >= 1, got {self.num_envs}")
        if int(self.nthread) < 1:
            raise ValueError(f"{type(self).__name__} nthread: expected >= 1, got {self.nthread}")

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
        self.randomization.validate(type(self).__name__)
        if self.rewards is not None:
            defaults = dict(reward_rows(type(self.rewards)()))
            for name, row in reward_rows(self.rewards):
                _check_row(f"{type(self).__name__} rewards.{name}", row, defaults[name])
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

        d = {"class": type(self).__name__, **self.to_dict()}
        atomic_write_text(path, yaml.safe_dump(d, sort_keys=False))
        return Path(path)

    @classmethod
    def load(cls, path):
        """A config saved by :meth:`save` (keys resolved as :func:`apply_overrides` does, so a
        file written before the tables existed, with flat ``ball_mass`` ..., loads too)."""
        import yaml

        d = yaml.safe_load(Path(path).read_text())
        d.pop("class", None)
        cfg = cls()
        apply_overrides(cfg, d)
        return cfg


def resolve_key(cfg: TaskConfig, key: str) -> str:
    """The dotted path of override ``key`` in ``cfg`` (module docstring): dotted keys as they
    are; a plain key: a field of ``cfg``, else ``observation.<key>``, else ``randomization.<key>``.
    An unknown key raises ``ValueError`` listing the valid ones."""
    if "." in key:
        return key
    names = lambda obj: [f.name for f in dataclasses.fields(obj)]  # noqa: E731
    if key in names(cfg):
        return key
    if key in names(cfg.observation) and key != "representation":
        return f"observation.{key}"
    if key in names(cfg.randomization):
        return f"randomization.{key}"
    raise ValueError(f"unknown option {key!r}: not a field of {type(cfg).__name__} ({names(cfg)}), of its observation "
                     f"({names(cfg.observation)}) or of its randomization table ({names(cfg.randomization)}); "
                     f"nested keys are dotted, e.g. rewards.<term>.weight")


def apply_overrides(cfg: TaskConfig, overrides: dict) -> TaskConfig:
    """Set each ``key: value`` of ``overrides`` on ``cfg`` (keys resolved by :func:`resolve_key`,
    values cast by :func:`~copskin.io.configs.set_dotted`); ``noise=True/False`` switches the
    observation noise on or off. Returns ``cfg`` (not validated)."""
    for key, value in overrides.items():
        path = resolve_key(cfg, key)
        if path == "observation.noise" and isinstance(value, bool):
            value = NoiseConfig(enabled=value)
        set_dotted(cfg, path, value)
    return cfg
