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


def guard2(delta) -> "float | torch.Tensor":
    """``δ²`` for the distance guard, shaped to add to ``(..., N)`` squared distances: a float,
    or one value per stacked array (a tensor broadcasting with the batch, unsqueezed over N)."""
    return delta * delta if not torch.is_tensor(delta) else (delta * delta).unsqueeze(-1)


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
    inv_d = torch.rsqrt((diff * diff).sum(-1) + guard2(delta))
    return normalize((inv_d.unsqueeze(-1) * normals).sum(-2))


def project_to_surface(points: torch.Tensor, positions: torch.Tensor, normals: torch.Tensor,
                       pitch, shape_operators: torch.Tensor | None = None,
                       iterations: int = 3) -> torch.Tensor:
    """Move points onto the taxel surface: a smooth blend of per-taxel quadric patches.

    Taxel ``i`` predicts the signed distance (along the inward normal) from ``p`` to the surface
    ``g_i(p) = n_i·(p_i − p) + ½ (p − p_i)ᵀ K_i (p − p_i)`` (``K_i`` from
    :func:`~copskin.tactile.geometry.fit_shape_operators`; ``None`` means flat tangent planes).
    The blend ``g(p) = Σ ω_i g_i(p)`` uses local, interpolating weights
    ``ω_i ∝ exp(−‖p − p_i‖² / 2s²) / (‖p − p_i‖² + δ²)``, ``s = pitch / 2`` (so the surface passes
    through every taxel), and each iteration moves
    ``p ← p + g(p) n(p)`` along the blended patch normal ``n(p) ∝ Σ ω_i (n_i − K_i (p − p_i))``. Exact in one step
    for a flat array; on the curved XELA fingertip it reproduces an independent fit of the pad
    surface to a small fraction of a millimetre (tested).
    """
    delta = DELTA_PER_PITCH * pitch  # a float, or one pitch per stacked array (batch-shaped)
    d2_guard = guard2(delta)
    s2 = 2.0 * (0.5 * pitch) ** 2
    if torch.is_tensor(s2):
        s2 = s2.unsqueeze(-1)
    p = points
    for _ in range(iterations):
        diff = positions - p.unsqueeze(-2)
        d2 = (diff * diff).sum(-1)
        logw = -d2 / s2 - torch.log(d2 + d2_guard)
        omega = torch.softmax(logw, dim=-1)
        g = (normals * diff).sum(-1)
        local_n = normals
        if shape_operators is not None:
            kd = torch.einsum("...nij,...nj->...ni", shape_operators, diff)
            g = g + 0.5 * (diff * kd).sum(-1)
            local_n = normals + kd
        n = normalize((omega.unsqueeze(-1) * local_n).sum(-2))
        p = p + (omega * g).sum(-1, keepdim=True) * n
    return p
