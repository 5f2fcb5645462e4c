"""Quaternion helpers in torch, MuJoCo's convention ``(w, x, y, z)``, any leading batch shape.

``quat_mul_t(a, b)`` is the Hamilton product (rotation ``a`` after ``b``); ``rpy_quat_t(r, p, y)``
the rotation ``Rz(y) Ry(p) Rx(r)`` (fixed axes x, then y, then z; radians);
``quat_rotate_t(q, v) = R(q) v`` for unit ``q``; ``peg_tilt(q)`` the angle between ``R(q) e_z``
and ``e_z`` (rad).
"""

from __future__ import annotations

import torch

__all__ = ["quat_mul_t", "rpy_quat_t", "quat_rotate_t", "peg_tilt"]


def quat_mul_t(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """The Hamilton product ``a ⊗ b`` of ``(..., 4)`` quaternions (w, x, y, z): ``R(a ⊗ b) =
    R(a) R(b)`` — the rotation ``b`` then ``a``. copskin's one quaternion product (numpy callers
    go through it too)."""
    w1, x1, y1, z1 = a.unbind(-1)
    w2, x2, y2, z2 = b.unbind(-1)
    return torch.stack([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                        w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2], -1)


def rpy_quat_t(roll: torch.Tensor, pitch: torch.Tensor, yaw: torch.Tensor) -> torch.Tensor:
    """Quaternion of ``Rz(yaw) Ry(pitch) Rx(roll)`` (fixed axes x, y, z)."""
    def axis(a, k):
        q = torch.zeros(a.shape + (4,), dtype=a.dtype)
        q[..., 0] = torch.cos(a / 2)
        q[..., 1 + k] = torch.sin(a / 2)
        return q
    return quat_mul_t(axis(yaw, 2), quat_mul_t(axis(pitch, 1), axis(roll, 0)))


def quat_rotate_t(q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """Rotate vectors ``v (..., 3)`` by unit quaternions ``q (..., 4)``."""
    w, u = q[..., :1], q[..., 1:]
    t = 2.0 * torch.cross(u, v, dim=-1)
    return v + w * t + torch.cross(u, t, dim=-1)


def peg_tilt(quat: torch.Tensor) -> torch.Tensor:
    """Angle (rad) between the peg's axis ``R e_z`` and world ``z``: ``acos(1 − 2(x² + y²))``."""
    q = quat / quat.norm(dim=-1, keepdim=True)
    return torch.arccos((1.0 - 2.0 * (q[..., 1] ** 2 + q[..., 2] ** 2)).clamp(-1.0, 1.0))
