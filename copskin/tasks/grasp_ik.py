"""Fingertip inverse kinematics for the insertion grasp: put pad points on a handle.

A *pinch* places the curved-tip pads of index, middle and thumb on the handle's surface: for
each finger ``f`` a point ``p_S`` of its tip pad (:func:`copskin.sim.probe.pad_point`, in the
module frame ``S``) with inward normal ``n_S`` must reach a world target ``t_f`` with its inward
normal along ``m_f`` (pointing away from the handle's axis, since the peg pushes *into* the pad).

Each finger is a 4-joint chain, solved on its own by damped least squares (Levenberg–Marquardt)
on the stacked error ``e = [t − p_W ; w (n_W × m)]`` with MuJoCo's point Jacobians
(``mj_jac`` at the pad body): ``Δq = Jᵀ (J Jᵀ + λ² I)⁻¹ e``, clamped to the joint limits; five
equations in four unknowns, so the normal is met in the least-squares sense (weight ``w`` in m/rad).
"""

from __future__ import annotations

from typing import Mapping

import numpy as np

from copskin.robot.hand_data import FINGERS, JOINT_LIMITS, JOINT_NAMES

__all__ = ["TIP_MODULE", "pad_world", "finger_ik"]

TIP_MODULE = {"index": "index_tip", "middle": "middle_tip", "ring": "ring_tip", "thumb": "thumb_tip"}
_LO = np.array([JOINT_LIMITS[j][0] for j in JOINT_NAMES])
_HI = np.array([JOINT_LIMITS[j][1] for j in JOINT_NAMES])


def pad_world(model, data, module: str, p_s, n_s) -> tuple[np.ndarray, np.ndarray]:
    """World point and inward normal of the pad point ``p_s`` / normal ``n_s`` of ``module``
    (after ``mj_kinematics``)."""
    site = data.site(f"module/{module}")
    R = site.xmat.reshape(3, 3)
    return site.xpos + R @ np.asarray(p_s), R @ np.asarray(n_s)


def finger_ik(model, data, hand_qpos: np.ndarray, hand_dof: np.ndarray, q0: np.ndarray,
              targets: Mapping[str, tuple], iters: int = 60, normal_weight: float = 0.02,
              damping: float = 1e-3) -> tuple[np.ndarray, dict]:
    """Solve each finger in ``targets`` = ``{finger: (p_s, n_s, t_w, m_w)}`` from the 16 joint
    angles ``q0`` (hardware order); fingers not named keep ``q0``. ``hand_qpos`` / ``hand_dof``
    are the hand joints' qpos and dof addresses. Returns ``(q (16,), {finger: (position error m,
    normal error rad)})``; ``data.qpos`` is left at the solution."""
    import mujoco

    q = np.clip(np.asarray(q0, dtype=float).copy(), _LO, _HI)
    jacp = np.zeros((3, model.nv))
    jacr = np.zeros((3, model.nv))
    err = {}
    for f, (p_s, n_s, t_w, m_w) in targets.items():
        if f not in FINGERS:
            raise ValueError(f"finger_ik targets: unknown finger {f!r}; expected one of {FINGERS}")
        module = TIP_MODULE[f]
        k = FINGERS.index(f)
        cols = hand_dof[4 * k: 4 * k + 4]
        m_w = np.asarray(m_w, float) / np.linalg.norm(m_w)
        body = model.body(f"pad/{module}").id
        for _ in range(iters):
            data.qpos[hand_qpos] = q
            mujoco.mj_kinematics(model, data)
            mujoco.mj_comPos(model, data)  # cdof, which mj_jac needs
            p, n = pad_world(model, data, module, p_s, n_s)
            e = np.concatenate([np.asarray(t_w) - p, normal_weight * np.cross(n, m_w)])
            mujoco.mj_jac(model, data, jacp, jacr, p, body)
            J = np.concatenate([jacp[:, cols], normal_weight * jacr[:, cols]])
            dq = J.T @ np.linalg.solve(J @ J.T + damping ** 2 * np.eye(6), e)
            q[4 * k: 4 * k + 4] = np.clip(q[4 * k: 4 * k + 4] + dq, _LO[4 * k: 4 * k + 4], _HI[4 * k: 4 * k + 4])
        data.qpos[hand_qpos] = q
        mujoco.mj_kinematics(model, data)
        p, n = pad_world(model, data, module, p_s, n_s)
        err[f] = (float(np.linalg.norm(np.asarray(t_w) - p)), float(np.arccos(np.clip(n @ m_w, -1, 1))))
    return q, err
