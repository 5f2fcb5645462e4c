"""Per-sample kinematics of the calibrated module from the hand model (MuJoCo's own FK and
Jacobians, ``mujoco.mj_kinematics`` / ``mujoco.mj_jac`` on :mod:`copskin.robot.allegro`).

For frame ``t`` with finger joint angles ``q_t (4,)`` and a point ``p_S`` in the module frame:

* ``R_BS (3, 3)``, ``o_BS (3,)``: the module frame in the hand base (palm) frame ``B``;
* ``J_B (3, 4)``: the position Jacobian ``∂p_B/∂q`` of the point fixed to the module's link,
  in ``B``, columns in the finger's joint order;
* ``C = −J_Bᵀ R_BS (4, 3)``: maps a force acting on the link at the point, expressed in ``S``,
  to the joint torques that balance it statically (``τ = −Jᵀ f``, gravity tared).

The other fingers' joints stay at 0; they do not move this finger's chain.
"""

from __future__ import annotations

import numpy as np

from copskin.robot.allegro import HandConfig, build_model

from .dataset import finger_joints, finger_of_module

__all__ = ["ModuleKinematics"]


class ModuleKinematics:
    """FK and Jacobians of one module's point contacts for many frames (numpy float64)."""

    def __init__(self, module: str, model=None):
        import mujoco

        self.module = module
        self.finger = finger_of_module(module)
        self.model = model if model is not None else build_model(HandConfig(modules=[module]), taxel_sites=False)
        m = self.model
        self._mj = mujoco
        self.data = mujoco.MjData(m)
        self.joints = finger_joints(self.finger)
        self.qadr = np.array([m.jnt_qposadr[m.joint(j).id] for j in self.joints])
        self.dofs = np.array([m.jnt_dofadr[m.joint(j).id] for j in self.joints])
        self.site = m.site(f"module/{module}").id
        self.body = m.body(f"pad/{module}").id
        self.palm = m.body("palm").id

    def __call__(self, q: np.ndarray, points_s: np.ndarray):
        """``q (T, 4)`` rad, ``points_s (T, 3)`` m → ``(R_BS (T, 3, 3), o_BS (T, 3), J_B (T, 3, 4))``."""
        q = np.asarray(q, dtype=np.float64)
        pts = np.asarray(points_s, dtype=np.float64)
        if q.ndim != 2 or q.shape[1] != 4:
            raise ValueError(f"ModuleKinematics q: expected shape (T, 4), got {q.shape}")
        if pts.shape != (q.shape[0], 3):
            raise ValueError(f"ModuleKinematics points_s: expected shape ({q.shape[0]}, 3), got {pts.shape}")
        mj, m, d = self._mj, self.model, self.data
        T = q.shape[0]
        R_bs = np.empty((T, 3, 3))
        o_bs = np.empty((T, 3))
        J_b = np.empty((T, 3, 4))
        jacp = np.zeros((3, m.nv))
        for t in range(T):
            d.qpos[self.qadr] = q[t]
            mj.mj_kinematics(m, d)
            mj.mj_comPos(m, d)
            R_ws = d.site_xmat[self.site].reshape(3, 3)
            o_ws = d.site_xpos[self.site]
            R_wb = d.xmat[self.palm].reshape(3, 3)
            o_wb = d.xpos[self.palm]
            p_w = o_ws + R_ws @ pts[t]
            mj.mj_jac(m, d, jacp, None, p_w, self.body)
            R_bs[t] = R_wb.T @ R_ws
            o_bs[t] = R_wb.T @ (o_ws - o_wb)
            J_b[t] = R_wb.T @ jacp[:, self.dofs]
        return R_bs, o_bs, J_b

    def torque_maps(self, q: np.ndarray, points_s: np.ndarray) -> np.ndarray:
        """``C = −J_Bᵀ R_BS (T, 4, 3)``: the balancing joint torques per unit force in ``S``."""
        R_bs, _, J_b = self(q, points_s)
        return -np.einsum("tki,tkj->tij", J_b, R_bs)
