"""Rotations for learning taxel orientations: the R9+SVD parameterisation.

A rotation is parameterised by a free matrix ``P ∈ R^{3×3}`` and projected onto SO(3) with the
special orthogonal Procrustes solution ``SVD⁺(P) = U diag(1, 1, det(U Vᵀ)) Vᵀ`` where
``P = U Σ Vᵀ``: the rotation closest to ``P`` in Frobenius norm (paper Sec. 3.3, following
Geist et al. 2024). A naive ``torch.linalg.svd`` backward is NaN whenever two singular values
coincide — at the identity and at every rotation, i.e. exactly at the natural initial guess —
so the projection uses ``roma.special_procrustes``, whose custom backward is finite there.

Shapes: any leading batch ``(..., 3, 3)``.
"""

from __future__ import annotations

import roma
import torch

__all__ = ["svd_project", "RotationParameters", "geodesic_angle", "random_rotation",
           "rotation_about"]


def _check_mats(name: str, x: torch.Tensor) -> None:
    if not isinstance(x, torch.Tensor) or not x.is_floating_point():
        raise ValueError(f"{name}: expected a floating-point torch.Tensor")
    if x.dim() < 2 or x.shape[-2:] != (3, 3):
        raise ValueError(f"{name}: expected shape (..., 3, 3), got {tuple(x.shape)}")
    if not bool(torch.isfinite(x).all()):
        raise ValueError(f"{name}: contains NaN or Inf")


def svd_project(p: torch.Tensor) -> torch.Tensor:
    """Project matrices ``(..., 3, 3)`` onto SO(3) (R9+SVD with determinant correction)."""
    _check_mats("p", p)
    shape = p.shape
    return roma.special_procrustes(p.reshape(-1, 3, 3)).reshape(shape)


def geodesic_angle(r1: torch.Tensor, r2: torch.Tensor) -> torch.Tensor:
    """Angle (rad) of ``r1ᵀ r2`` for rotations ``(..., 3, 3)``: ``acos((tr − 1)/2)``, clamped."""
    _check_mats("r1", r1)
    _check_mats("r2", r2)
    tr = torch.einsum("...ji,...ji->...", r1, r2)
    return torch.acos(((tr - 1.0) / 2.0).clamp(-1.0, 1.0))


def rotation_about(axis: torch.Tensor, angle: torch.Tensor) -> torch.Tensor:
    """Rotation matrices ``(..., 3, 3)`` about unit ``axis (..., 3)`` by ``angle (...)`` (rad)."""
    axis = axis / axis.norm(dim=-1, keepdim=True)
    return roma.rotvec_to_rotmat(axis * angle.unsqueeze(-1))


def random_rotation(shape: tuple[int, ...], max_angle: float, generator: torch.Generator | None = None,
                    dtype: torch.dtype = torch.float64) -> torch.Tensor:
    """Random rotations ``(*shape, 3, 3)`` about uniform random axes by angles ``U(0, max_angle)``."""
    if not max_angle >= 0:
        raise ValueError(f"max_angle: expected >= 0 rad, got {max_angle}")
    axis = torch.randn((*shape, 3), generator=generator, dtype=dtype)
    angle = torch.rand(tuple(shape), generator=generator, dtype=dtype) * max_angle
    return rotation_about(axis, angle)


class RotationParameters(torch.nn.Module):
    """Learnable rotations ``(N, 3, 3)`` stored as free matrices and read through :func:`svd_project`.

    Initialised at ``init (N, 3, 3)`` (for example the nominal taxel rotations), where the
    projection is the identity map and its gradient is finite.
    """

    def __init__(self, init: torch.Tensor):
        super().__init__()
        _check_mats("init", init)
        self.raw = torch.nn.Parameter(init.detach().clone())

    def forward(self) -> torch.Tensor:
        return svd_project(self.raw)
