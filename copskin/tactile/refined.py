"""The refined CoP estimator (``method="refined"`` of :func:`copskin.tactile.cop.taxels_to_cop`).

The maximum-likelihood fit of the stress-spread model (:mod:`.spread`) to *all* taxel
readings: from the most loaded taxel, a closed-form Gaussian fit of ``log ‖f_i‖``
(:func:`gaussian_point`, exact for a normal load, since then ``‖f_i‖ = |f_n| w_i``) projected
onto the taxel surface, then a fixed number of joint Gauss–Newton steps on
``Σ_i ‖M_i(p) f − f_i‖²`` over the point (in the surface tangent plane) and the force
(:func:`gauss_newton_step`), each point kept within one pitch of a taxel
(:func:`keep_on_array`). Fixed iteration count: batched and differentiable.
"""

from __future__ import annotations

import torch

from .spread import TINY_FORCE, apply_m, normal_equations, solve3, spread_model
from .surface import normalize, project_to_surface

__all__ = ["gaussian_point", "gauss_newton_step", "keep_on_array", "tangent_basis", "clamp_norm"]

_FD_STEP = 1e-3  # finite-difference step of the refined Jacobian, in units of σ


def gaussian_point(p0, positions, fnorm, act, sigma, surf):
    """Closed-form point from ``log ‖f_i‖ = c − ‖u_i‖²/2 + u_i·x`` with ``u_i = (p_i − p0)/σ``,
    ``x = (p − p0)/σ`` (exact for a normal load): weighted least squares (weights ``‖f_i‖²``,
    the inverse variance of ``log ‖f_i‖``) with a small ridge on ``x``, step ≤ 1 pitch from the
    most loaded taxel ``p0``, then projected onto the taxel surface."""
    sig = sigma.unsqueeze(-1).unsqueeze(-1)
    u = (positions - p0.unsqueeze(-2)) / sig
    om = fnorm * fnorm * act
    y = torch.log(torch.where(act > 0, fnorm, torch.ones_like(fnorm))) + 0.5 * (u * u).sum(-1)
    x1 = torch.cat([torch.ones_like(u[..., :1]), u], -1)  # (..., N, 4)
    h = torch.einsum("...n,...ni,...nj->...ij", om, x1, x1)
    g = torch.einsum("...n,...n,...ni->...i", om, y, x1)
    ridge = torch.tensor([1e-9, 1e-3, 1e-3, 1e-3], dtype=p0.dtype, device=p0.device)
    h = h + (om.sum(-1)[..., None, None] + TINY_FORCE) * torch.diag_embed(ridge.expand_as(g))
    x = torch.linalg.solve(h, g.unsqueeze(-1)).squeeze(-1)[..., 1:]
    x = clamp_norm(x, surf[2] / sigma)
    return keep_on_array(project_to_surface(p0 + sigma.unsqueeze(-1) * x, *surf), positions, surf[2])


def gauss_newton_step(point, positions, normals, forces, valid, sigma, lam, delta, surf):
    """One joint Gauss–Newton step on ``r_i = M_i(p) f − f_i`` over (tangent step, force).

    Unknowns: ``α ∈ R²`` (tangent step in units of σ) and ``δf ∈ R³``; the Jacobian in ``α`` is
    the central difference of ``M(p) f`` along the two tangent directions. Returns the new
    point, moved back onto the surface (one projection step; the steps shrink as it converges),
    step ≤ 1 pitch.
    """
    w, b, n = spread_model(point, positions, normals, sigma, delta)
    ata, atb = normal_equations(w, b, n, valid, forces, lam)
    force = solve3(ata, atb)
    t1, t2 = tangent_basis(n)
    sig = sigma.unsqueeze(-1)
    # central differences of M(p) f along σ·t1, σ·t2 in one batched evaluation (forward-mode AD
    # is exact too, but ~50x slower per call in eager PyTorch); relative error ~1e-6
    h = _FD_STEP
    probes = torch.stack([point + h * sig * t1, point - h * sig * t1,
                          point + h * sig * t2, point - h * sig * t2, point])
    ww, bb, nn = spread_model(probes, positions, normals, sigma, delta)
    out = apply_m(ww, bb, nn, force)
    pred = out[4]
    j1 = (out[0] - out[1]) / (2 * h)
    j2 = (out[2] - out[3]) / (2 * h)
    vm = valid.unsqueeze(-1)
    r = (pred - forces) * vm
    j1, j2 = j1 * vm, j2 * vm
    jp = torch.stack([j1, j2], -1)  # (..., N, 3, 2)
    h_pp = torch.einsum("...nka,...nkb->...ab", jp, jp)
    # A-columns: Σ M_iᵀ J_a,i = Σ w_i (n (b_i·J) + P J)
    wj = w.unsqueeze(-1).unsqueeze(-1) * jp * vm.unsqueeze(-1)
    bj = (b.unsqueeze(-1) * wj).sum(-2).sum(-2)  # (..., 2)
    sj = wj.sum(-3)  # (..., 3, 2)
    nj = (n.unsqueeze(-1) * sj).sum(-2)  # (..., 2)
    h_fp = n.unsqueeze(-1) * bj.unsqueeze(-2) + sj - n.unsqueeze(-1) * nj.unsqueeze(-2)  # (..., 3, 2)
    g_p = torch.einsum("...nka,...nk->...a", jp, r)
    ata_r, atb_r = normal_equations(w, b, n, valid, r, torch.zeros_like(lam))
    h = torch.cat([torch.cat([h_pp, h_fp.transpose(-1, -2)], -1), torch.cat([h_fp, ata], -1)], -2)
    g = torch.cat([g_p, atb_r + (lam * lam).unsqueeze(-1) * force], -1)
    scale = torch.diagonal(h_pp, dim1=-2, dim2=-1).sum(-1)  # ∝ load², so the step is scale-free
    damp = torch.tensor([1.0, 1.0, 0.0, 0.0, 0.0], dtype=h.dtype, device=h.device)
    h = h + (1e-6 * scale + 1e-20)[..., None, None] * torch.diag_embed(damp.expand_as(g))
    step = -torch.linalg.solve(h, g.unsqueeze(-1)).squeeze(-1)[..., :2]
    step = clamp_norm(step, surf[2] / sigma)
    new = point + sig * (step[..., :1] * t1 + step[..., 1:] * t2)
    return keep_on_array(project_to_surface(new, *surf, iterations=1), positions, surf[2])


def keep_on_array(point, positions, pitch, reach: float = 1.0):
    """Pull points back to within ``reach · pitch`` of their nearest taxel.

    The covered area of an array lies within about one pitch of a taxel; beyond it the model
    can explain idle noise by a large force far off the edge (measured before this guard: a
    single 26 mN noise reading on an edge taxel grew into a 1.2 N contact 8 mm outside the
    patch)."""
    diff = point.unsqueeze(-2) - positions
    d2 = (diff * diff).sum(-1)
    near = d2.argmin(-1, keepdim=True)
    p_near = torch.take_along_dim(positions.expand(*d2.shape, 3), near.unsqueeze(-1), -2).squeeze(-2)
    off = point - p_near
    limit = reach * pitch * torch.ones_like(off[..., 0])
    return p_near + clamp_norm(off, limit)


def tangent_basis(n: torch.Tensor):
    """Two unit vectors spanning the plane ⟂ n (any basis: the step does not depend on it)."""
    ex = torch.zeros_like(n)
    ex[..., 0] = 1.0
    ey = torch.zeros_like(n)
    ey[..., 1] = 1.0
    ref = torch.where((n[..., :1].abs() < 0.9), ex, ey)
    t1 = normalize(ref - n * (n * ref).sum(-1, keepdim=True))
    t2 = torch.linalg.cross(n, t1)
    return t1, t2


def clamp_norm(x: torch.Tensor, limit: torch.Tensor) -> torch.Tensor:
    """Scale vectors ``(..., k)`` down to norm ≤ ``limit (...)``."""
    norm = torch.sqrt((x * x).sum(-1, keepdim=True) + 1e-30)
    return x * torch.clamp(limit.unsqueeze(-1) / norm, max=1.0)
