"""Actuator and joint parameters of the simulated hand, as named, settable parameters.

Each joint ``j`` is driven by a PD position servo (MuJoCo ``position``-like actuator):

    τ_j = clip( kp_j (q*_j − q_j) − kv_j q̇_j,  −τmax_j, τmax_j )

with ``q*`` the control (rad, clamped to the joint range), plus passive joint terms: viscous
``damping`` (N·m·s/rad), rotor ``armature`` (kg·m²) and Coulomb ``frictionloss`` (N·m).
In MuJoCo terms: ``actuator_gainprm[:, 0] = kp``, ``actuator_biasprm[:, :3] = (0, −kp, −kv)``,
``actuator_forcerange = ±τmax``, ``dof_damping``, ``dof_armature``, ``dof_frictionloss``.

:func:`apply_to_model` writes one parameter set into an ``MjModel``; :func:`apply_to_batch`
writes per-simulation values (arrays ``(nsim, 16)`` or broadcastable) into a
``mujoco.batch.Batch`` by expanding those model fields, for domain randomization and system
identification. Joint order is the hardware order (``hand_data.JOINT_NAMES``).
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from .hand_data import HAND_CONTYPE, JOINT_NAMES, TORQUE_LIMITS

__all__ = ["HandDynamics", "PARAMETERS", "apply_to_model", "apply_to_batch", "joint_dof_ids", "hand_geom_ids",
           "set_hand_friction"]

#: names of the per-joint parameters, in the order of :class:`HandDynamics`' fields
PARAMETERS = ("kp", "kv", "torque_limit", "damping", "armature", "frictionloss")


def _default_torque() -> tuple[float, ...]:
    return tuple(TORQUE_LIMITS[j] for j in JOINT_NAMES)


@dataclass
class HandDynamics:
    """Per-joint actuator and joint parameters; each field is a scalar or 16 values.

    Defaults: the paper's balancing gains ``kp = 6.0`` N·m/rad, ``kv = 0.15`` N·m·s/rad; the
    per-joint torque caps of hardware.md; damping 0.1, armature 0.001, friction loss 0.01
    (common simulation practice for this hand).
    """

    kp: Any = 6.0
    kv: Any = 0.15
    torque_limit: Any = field(default_factory=_default_torque)
    damping: Any = 0.1
    armature: Any = 0.001
    frictionloss: Any = 0.01

    def per_joint(self) -> dict[str, np.ndarray]:
        """Each parameter as a ``(16,)`` float64 array; raises on wrong sizes or bad values."""
        out = {}
        for f in fields(self):
            v = np.asarray(getattr(self, f.name), dtype=np.float64)
            if v.ndim == 0:
                v = np.full(16, float(v))
            if v.shape != (16,):
                raise ValueError(f"HandDynamics {f.name}: expected a scalar or 16 values, got shape {v.shape}")
            if not np.all(np.isfinite(v)) or np.any(v < 0):
                raise ValueError(f"HandDynamics {f.name}: expected finite values >= 0, got {v}")
            if f.name == "torque_limit" and np.any(v <= 0):
                raise ValueError(f"HandDynamics torque_limit: expected positive caps, got {v}")
            out[f.name] = v
        return out


def joint_dof_ids(model) -> tuple[np.ndarray, np.ndarray]:
    """``(actuator ids, dof ids)`` of the 16 hand joints in hardware order."""
    import mujoco

    act = np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, j) for j in JOINT_NAMES])
    jnt = np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in JOINT_NAMES])
    if np.any(act < 0) or np.any(jnt < 0):
        raise ValueError("model: expected the 16 hand joints and actuators named as in JOINT_NAMES")
    return act, model.jnt_dofadr[jnt]


def apply_to_model(model, dyn: HandDynamics) -> None:
    """Write ``dyn`` into ``model`` (in place)."""
    p = dyn.per_joint()
    act, dof = joint_dof_ids(model)
    model.actuator_gainprm[act, 0] = p["kp"]
    model.actuator_biasprm[act, 0] = 0.0
    model.actuator_biasprm[act, 1] = -p["kp"]
    model.actuator_biasprm[act, 2] = -p["kv"]
    model.actuator_forcerange[act, 0] = -p["torque_limit"]
    model.actuator_forcerange[act, 1] = p["torque_limit"]
    model.dof_damping[dof] = p["damping"]
    model.dof_armature[dof] = p["armature"]
    model.dof_frictionloss[dof] = p["frictionloss"]


def apply_to_batch(batch, model, **values) -> None:
    """Set per-simulation parameters in a ``mujoco.batch.Batch`` of ``model``.

    ``values``: any of :data:`PARAMETERS`, each an array broadcastable to ``(nsim, 16)``
    (a scalar, ``(16,)``, ``(nsim, 1)`` or ``(nsim, 16)``). Unnamed parameters keep their values.
    Armature changes the mass matrix constants, so ``set_const()`` runs after it.
    """
    unknown = set(values) - set(PARAMETERS)
    if unknown:
        raise ValueError(f"apply_to_batch: unknown parameter(s) {sorted(unknown)}; expected {PARAMETERS}")
    act, dof = joint_dof_ids(model)
    nsim = batch.nsim
    arr = {}
    for k, v in values.items():
        a = np.asarray(v, dtype=np.float64)
        try:
            a = np.broadcast_to(a, (nsim, 16))
        except ValueError:
            raise ValueError(f"apply_to_batch {k}: expected a shape broadcastable to ({nsim}, 16), got {a.shape}")
        if not np.all(np.isfinite(a)) or np.any(a < 0):
            raise ValueError(f"apply_to_batch {k}: expected finite values >= 0")
        arr[k] = a
    if "kp" in arr or "kv" in arr:
        gain = batch.expand("actuator_gainprm")
        bias = batch.expand("actuator_biasprm")
        if "kp" in arr:
            gain[:, act, 0] = arr["kp"]
            bias[:, act, 1] = -arr["kp"]
        if "kv" in arr:
            bias[:, act, 2] = -arr["kv"]
    if "torque_limit" in arr:
        fr = batch.expand("actuator_forcerange")
        fr[:, act, 0] = -arr["torque_limit"]
        fr[:, act, 1] = arr["torque_limit"]
    for k in ("damping", "armature", "frictionloss"):
        if k in arr:
            batch.expand(f"dof_{k}")[:, dof] = arr[k]
    if "armature" in arr:
        batch.set_const()


def hand_geom_ids(model) -> np.ndarray:
    """Ids of the hand's collision geoms (links, pads, tip shields): those with the hand's
    ``contype`` bit (see :data:`copskin.robot.hand_data.HAND_CONTYPE`)."""
    ids = np.nonzero(model.geom_contype & HAND_CONTYPE)[0]
    if len(ids) == 0:
        raise ValueError("model: expected a hand built by copskin.robot.allegro.build (no hand geoms found)")
    return ids


def set_hand_friction(batch, model, sliding) -> None:
    """Per-simulation sliding friction of every hand geom (domain randomization).

    ``sliding``: a scalar or ``(nsim,)`` coefficients (> 0). MuJoCo combines the two geoms of a
    contact by the maximum by default, so the object's own friction still matters; torsional
    and rolling coefficients are left as they are."""
    mu = np.asarray(sliding, dtype=np.float64)
    try:
        mu = np.broadcast_to(mu, (batch.nsim,))
    except ValueError:
        raise ValueError(f"set_hand_friction sliding: expected a scalar or ({batch.nsim},) values, got {mu.shape}")
    if not np.all(np.isfinite(mu)) or np.any(mu <= 0):
        raise ValueError("set_hand_friction sliding: expected finite coefficients > 0")
    ids = hand_geom_ids(model)
    fr = batch.expand("geom_friction")
    fr[:, ids, 0] = mu[:, None]
