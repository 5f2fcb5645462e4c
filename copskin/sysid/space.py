"""The identified parameters: which, for which joints, on what log-scale bounds.

A parameter vector ``x`` holds ``log`` of the physical values, joint-major:
``x[i·P + p] = log(value of parameter p of joint i)`` for the ``i``-th fitted joint and the
``p``-th name of ``names``. Names are fields of :class:`~copskin.robot.dynamics.HandDynamics`:

* ``kp`` — the simulated *stiffness* (N·m/rad) of the joint's position servo,
* ``kv`` — the simulated *damping* (N·m·s/rad) of the servo (as IsaacSim's drive damping),
* ``frictionloss`` — Coulomb *friction* loss (N·m),
* ``armature`` — rotor inertia (kg·m²), optional,
* ``damping`` — passive joint damping (N·m·s/rad), optional; it acts like ``kv`` except under
  torque saturation, so fitting both is nearly degenerate.

Default bounds are relative to the gains the hand ran with (``kp``, ``kv`` within a factor 10
either way) and absolute for the rest. ``u ∈ [0, 1]^n`` is ``x`` normalised to its bounds
(CMA-ES searches there).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from copskin.robot.dynamics import HandDynamics
from copskin.robot.hand_data import JOINT_NAMES

__all__ = ["ParameterSpace", "IDENTIFIABLE", "default_bounds"]

IDENTIFIABLE = ("kp", "kv", "frictionloss", "armature", "damping")


def default_bounds(kp: float, kv: float) -> dict[str, tuple[float, float]]:
    """Physical bounds per parameter name for a hand run with gains ``kp``, ``kv``."""
    return {"kp": (kp / 10.0, kp * 10.0), "kv": (max(kv, 1e-3) / 10.0, max(kv, 1e-3) * 10.0),
            "frictionloss": (1e-4, 0.3), "armature": (1e-5, 1e-2), "damping": (1e-3, 1.0)}


@dataclass
class ParameterSpace:
    """``names`` identified for ``joints``, physical ``bounds`` per name, around ``nominal``."""

    joints: tuple[str, ...]
    names: tuple[str, ...]
    bounds: dict
    nominal: HandDynamics

    def __post_init__(self):
        self.joints = tuple(self.joints)
        self.names = tuple(self.names)
        bad = [n for n in self.names if n not in IDENTIFIABLE]
        if bad or not self.names or len(set(self.names)) != len(self.names):
            raise ValueError(f"parameters: expected distinct names from {IDENTIFIABLE}, got {list(self.names)}")
        badj = [j for j in self.joints if j not in JOINT_NAMES]
        if badj or not self.joints:
            raise ValueError(f"joints: expected names from {JOINT_NAMES}, got {list(self.joints)}")
        for n in self.names:
            if n not in self.bounds:
                raise ValueError(f"bounds: no bounds for parameter {n!r}")
            lo, hi = self.bounds[n]
            if not (0 < lo < hi and np.isfinite(hi)):
                raise ValueError(f"bounds {n}: expected 0 < low < high, got ({lo}, {hi})")
        self._idx = np.array([JOINT_NAMES.index(j) for j in self.joints])
        lo = np.array([[np.log(self.bounds[n][0]) for n in self.names]] * len(self.joints)).ravel()
        hi = np.array([[np.log(self.bounds[n][1]) for n in self.names]] * len(self.joints)).ravel()
        self.lower, self.upper = lo, hi

    @property
    def size(self) -> int:
        return len(self.joints) * len(self.names)

    def labels(self) -> list[str]:
        return [f"{j}.{n}" for j in self.joints for n in self.names]

    def x0(self) -> np.ndarray:
        """``log`` of the nominal values, clipped into the bounds."""
        return np.clip(self.from_dynamics(self.nominal), self.lower, self.upper)

    def from_dynamics(self, dyn: HandDynamics) -> np.ndarray:
        p = dyn.per_joint()
        with np.errstate(divide="ignore"):
            return np.log(np.stack([p[n][self._idx] for n in self.names], axis=1)).ravel()

    def to_dynamics(self, x: np.ndarray, base: HandDynamics | None = None) -> HandDynamics:
        """``base`` (default the nominal) with the fitted joints' parameters set to ``exp(x)``."""
        x = np.asarray(x, dtype=np.float64)
        if x.shape != (self.size,):
            raise ValueError(f"x: expected {self.size} log-parameters, got shape {x.shape}")
        p = (base or self.nominal).per_joint()
        v = np.exp(x).reshape(len(self.joints), len(self.names))
        out = {}
        for k, n in enumerate(self.names):
            arr = p[n].copy()
            arr[self._idx] = v[:, k]
            out[n] = arr
        return replace(base or self.nominal, **out)

    def values(self, dyn: HandDynamics) -> np.ndarray:
        """``(joints, names)`` physical values of ``dyn``."""
        return np.exp(self.from_dynamics(dyn)).reshape(len(self.joints), len(self.names))

    def normalize(self, x: np.ndarray) -> np.ndarray:
        return (np.asarray(x) - self.lower) / (self.upper - self.lower)

    def denormalize(self, u: np.ndarray) -> np.ndarray:
        return self.lower + np.clip(np.asarray(u), 0.0, 1.0) * (self.upper - self.lower)

    def subspace(self, joints) -> "ParameterSpace":
        return ParameterSpace(tuple(joints), self.names, self.bounds, self.nominal)
