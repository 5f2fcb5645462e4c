"""The stress-spread forward model of a taxel array and its normal equations (paper Sec. 3.2).

For a contact force ``f`` at the point ``p`` (sensor frame ``S``, metres, newtons):
``d_i = ‖p_i − p‖`` (guarded: ``sqrt(d² + δ²)``), ``w_i = exp(−d_i² / 2σ²)``,
``n = normalize(Σ n_i / d_i)``, ``v_i = (p_i − p)/d_i``, ``u_i = w_i n_i + (1 − w_i) v_i``,
``b_i = u_i / ‖u_i‖`` and ``M_i = w_i (b_i nᵀ + I − n nᵀ)``; the taxel forces are ``f_i = M_i f``.

:func:`spread_model` gives ``(w, b, n)``, :func:`apply_m` the ``M_i f``, :func:`normal_equations`
``AᵀA + λ²I`` and ``Aᵀb`` of the least-squares force over a taxel mask, :func:`paper_system` the
same normal equations reduced to per-taxel scalars (the paper estimator's hot path), and
:func:`solve3` a batched 3×3 solve. Shared by both estimators (:mod:`.cop`, :mod:`.refined`) and
the calibration fits.
"""

from __future__ import annotations

import torch

from .surface import guard2, normalize

__all__ = ["spread_model", "apply_m", "normal_equations", "paper_system", "solve3", "weighted_sum", "as_batch_param",
           "TINY_FORCE"]

#: floor on force norms (N): keeps ‖f_i‖ and its logarithm finite at exactly zero force
TINY_FORCE = 1e-12


def spread_model(point: torch.Tensor, positions: torch.Tensor, normals: torch.Tensor,
                 sigma: torch.Tensor, delta: float):
    """Spread weights ``w (..., N)``, blended directions ``b (..., N, 3)`` and the normal at the
    point ``n (..., 3)`` for points ``(..., 3)``; ``sigma`` broadcasts with the batch ``(...)``."""
    diff = positions - point.unsqueeze(-2)
    d2 = (diff * diff).sum(-1)
    inv_d = torch.rsqrt(d2 + guard2(delta))
    w = torch.exp(-d2 / (2.0 * sigma.unsqueeze(-1) ** 2))
    n = normalize((inv_d.unsqueeze(-1) * normals).sum(-2))
    v = diff * inv_d.unsqueeze(-1)
    wu = w.unsqueeze(-1)
    b = normalize(wu * normals + (1.0 - wu) * v)
    return w, b, n


def apply_m(w, b, n, force):
    """``M_i f = w_i (b_i (n·f) + f − n (n·f))`` → ``(..., N, 3)``."""
    fn = (n * force).sum(-1, keepdim=True)
    tangential = force - n * fn
    return w.unsqueeze(-1) * (b * fn.unsqueeze(-2) + tangential.unsqueeze(-2))


def normal_equations(w, b, n, mask, taxel_forces, lam):
    """``AᵀA + λ²I (..., 3, 3)`` and ``Aᵀb (..., 3)`` over the taxels where ``mask`` is 1.

    With ``s_i = b_i − n (n·b_i)`` and ``P = I − n nᵀ``:
    ``M_iᵀM_i = w_i² (‖b_i‖² n nᵀ + n s_iᵀ + s_i nᵀ + P)``, ``M_iᵀ f_i = w_i (n (b_i·f_i) + P f_i)``.
    """
    wa = w * mask
    wa2 = wa * wa
    nb = (b * n.unsqueeze(-2)).sum(-1)
    return _assemble(n, wa2.sum(-1), (wa2 * (b * b).sum(-1)).sum(-1), (wa2.unsqueeze(-1) * b).sum(-2),
                     (wa2 * nb).sum(-1), (wa * (b * taxel_forces).sum(-1)).sum(-1),
                     (wa.unsqueeze(-1) * taxel_forces).sum(-2), lam)


def _assemble(n, w2, wb2, wa2_b, wa2_nb, bf, wf, lam):
    """Normal equations from the weighted sums ``Σw_i²``, ``Σw_i²‖b_i‖²``, ``Σw_i² b_i``,
    ``Σw_i² (n·b_i)``, ``Σw_i (b_i·f_i)`` and ``Σw_i f_i`` (weights already masked)."""
    S = wa2_b - n * wa2_nb.unsqueeze(-1)
    eye = torch.eye(3, dtype=n.dtype, device=n.device)
    nn = n.unsqueeze(-1) * n.unsqueeze(-2)
    ns = n.unsqueeze(-1) * S.unsqueeze(-2)
    lam2 = (lam * lam).unsqueeze(-1).unsqueeze(-1)
    ata = wb2[..., None, None] * nn + ns + ns.transpose(-1, -2) + w2[..., None, None] * (eye - nn) + lam2 * eye
    atb = n * bf.unsqueeze(-1) + wf - n * (n * wf).sum(-1, keepdim=True)
    return ata, atb


def weighted_sum(weights: torch.Tensor, vecs: torch.Tensor) -> torch.Tensor:
    """``Σ_n weights[..., n] vecs[..., n, :]``; one matrix product when ``vecs`` is ``(N, 3)``."""
    if vecs.dim() == 2:
        return torch.matmul(weights, vecs)
    return (weights.unsqueeze(-1) * vecs).sum(-2)


def _dots(vecs: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """``vecs[..., n, :] · v[..., :]`` → ``(..., N)``; one matrix product for ``(N, 3)`` geometry."""
    if vecs.dim() == 2:
        return torch.matmul(v, vecs.transpose(0, 1))
    return (vecs * v.unsqueeze(-2)).sum(-1)


def paper_system(point, positions, normals, forces, mask, sigma, delta, lam):
    """Normal at the point and the normal equations of the forward map, without any
    ``(..., N, 3, 3)`` or blended-direction tensor: every per-taxel vector product is reduced to
    a scalar first (``b_i = u_i / ‖u_i‖`` with ``u_i = w_i n_i + (1 − w_i) v_i``, and
    ``‖u_i‖² = w_i² + 2 w_i (1 − w_i) n_i·v_i + (1 − w_i)² ‖v_i‖²``), and sums over taxels of
    geometry terms are matrix products (``Σ c_i (p_i − p) = Σ c_i p_i − p Σ c_i``). Same numbers
    as :func:`spread_model` + :func:`normal_equations` (tested); several times fewer passes."""
    diff = positions - point.unsqueeze(-2)  # p_i − p
    d2 = (diff * diff).sum(-1)
    inv_d = torch.rsqrt(d2 + guard2(delta))  # 1 / d_i
    n = normalize(weighted_sum(inv_d, normals))  # n = normalize(Σ n_i / d_i)
    w = torch.exp(-d2 / (2.0 * sigma.unsqueeze(-1) ** 2))
    one_w = 1.0 - w
    ni_vi = ((normals * positions).sum(-1) - _dots(normals, point)) * inv_d  # n_i·v_i
    u_sq = w * w + 2.0 * w * one_w * ni_vi + one_w * one_w * d2 * inv_d * inv_d  # ‖u_i‖²
    inv_u = torch.rsqrt(u_sq + 1e-24)  # b_i = u_i / ‖u_i‖
    ni_n = _dots(normals, n)  # n_i·n
    di_n = _dots(positions, n) - (point * n).sum(-1, keepdim=True)  # (p_i − p)·n = d_i (v_i·n)
    bi_n = inv_u * (w * ni_n + one_w * inv_d * di_n)  # b_i·n
    wa = w * mask
    wa2 = wa * wa
    # Σ w_i² b_i = Σ c_n,i n_i + Σ c_p,i (p_i − p), c_n = w_i² w_i / ‖u_i‖, c_p = w_i² (1 − w_i) / (d_i ‖u_i‖)
    c_n = wa2 * inv_u * w
    c_p = wa2 * inv_u * one_w * inv_d
    sum_w2_b = weighted_sum(c_n, normals) + weighted_sum(c_p, positions) - point * c_p.sum(-1, keepdim=True)
    ni_fi = (normals * forces).sum(-1)  # n_i·f_i
    di_fi = (diff * forces).sum(-1)  # (p_i − p)·f_i
    sum_w_bf = (wa * inv_u * (w * ni_fi + one_w * inv_d * di_fi)).sum(-1)  # Σ w_i b_i·f_i
    sum_w_f = torch.matmul(wa.unsqueeze(-2), forces).squeeze(-2)  # Σ w_i f_i
    return n, _assemble(n, wa2.sum(-1), (wa2 * u_sq * inv_u * inv_u).sum(-1), sum_w2_b, (wa2 * bi_n).sum(-1),
                        sum_w_bf, sum_w_f, lam)


def solve3(a: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    """Solve a batch of symmetric 3×3 systems by the adjugate: rows of A⁻¹ are ``a_j × a_k / det``."""
    a0, a1, a2 = a[..., 0, :], a[..., 1, :], a[..., 2, :]
    c0 = torch.linalg.cross(a1, a2)
    c1 = torch.linalg.cross(a2, a0)
    c2 = torch.linalg.cross(a0, a1)
    det = (a0 * c0).sum(-1, keepdim=True)
    adj_y = torch.stack([(c0 * y).sum(-1), (c1 * y).sum(-1), (c2 * y).sum(-1)], -1)
    return adj_y / det


def as_batch_param(value, like: torch.Tensor) -> torch.Tensor:
    t = torch.as_tensor(value, dtype=like.dtype, device=like.device)
    return t.expand(torch.broadcast_shapes(t.shape, like.shape))
