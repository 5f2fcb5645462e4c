"""Guarded vector helpers and the taxel surface shared by the CoP model and the geometry.

Every function broadcasts: points ``(..., 3)`` against taxel geometry ``(..., N, 3)`` whose
leading dimensions broadcast with the points' (``(N, 3)`` for one array, ``(G, N, 3)`` for a
group of same-sized arrays evaluated together).

Guards (paper_spec "Decisions"): a distance is ``sqrt(‖Δ‖² + δ²)`` with ``δ = 1e-4 · pitch``,
so a taxel that coincides with a point dominates the inverse-distance weights, directions
``Δ/‖Δ‖`` become 0 there, and every gradient stays finite.
"""

from __future__ import annotations

import torch

DELTA_PER_PITCH = 1e-4


def safe_norm(x: torch.Tensor, tiny: float, dim: int = -1) -> torch.Tensor:
    """``sqrt(‖x‖² + tiny²)`` along ``dim``: finite gradient at ``x = 0``."""
    return torch.sqrt((x * x).sum(dim) + tiny * tiny)


def normalize(x: torch.Tensor, tiny: float = 1e-12, dim: int = -1) -> torch.Tensor:
    """``x / sqrt(‖x‖² + tiny²)``: unit length away from 0, 0 at 0, finite gradients."""
    return x / safe_norm(x, tiny, dim).unsqueeze(dim)


def idw_normal(points: torch.Tensor, positions: torch.Tensor, normals: torch.Tensor,
               delta: float) -> torch.Tensor:
    """Inverse-distance-weighted surface normal at ``points`` (paper, Shepard weights).

    ``n(p) = normalize(Σ_i n_i / d_i)``, ``d_i = sqrt(‖p_i − p‖² + δ²)`` over all taxels.

    Shapes: points ``(..., 3)``, positions/normals ``(..., N, 3)`` → ``(..., 3)``.
    """
    diff = positions - points.unsqueeze(-2)
    inv_d = torch.rsqrt((diff * diff).sum(-1) + delta * delta)
    return normalize((inv_d.unsqueeze(-1) * normals).sum(-2))


def project_to_surface(points: torch.Tensor, positions: torch.Tensor, normals: torch.Tensor,
                       pitch: float, iterations: int = 2) -> torch.Tensor:
    """Move points onto the blended tangent-plane surface of the taxels.

    ``h(p) = Σ ω_i n_i·(p_i − p) / Σ ω_i`` with ``ω_i = 1 / (‖p_i − p‖² + δ²)`` is the signed
    distance along the interpolated inward normal ``n(p)`` (see :func:`idw_normal`); each
    iteration sets ``p ← p + h(p) n(p)``. Exact in one step for a flat array.
    """
    delta = DELTA_PER_PITCH * pitch
    p = points
    for _ in range(iterations):
        diff = positions - p.unsqueeze(-2)
        omega = 1.0 / ((diff * diff).sum(-1) + delta * delta)
        h = (omega * (normals * diff).sum(-1)).sum(-1) / omega.sum(-1)
        n = idw_normal(p, positions, normals, delta)
        p = p + h.unsqueeze(-1) * n
    return p
