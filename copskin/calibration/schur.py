"""One damped Gauss–Newton (Levenberg–Marquardt) step with the Schur complement on per-frame
blocks, as in bundle adjustment — the solver of :func:`copskin.calibration.joint.refine_joint`.

Unknowns: per frame ``t`` (``S`` frames) a local block ``x_t ∈ Rᵏ`` and ``K`` globals ``θ``
shared by all frames, of which only ``φ = Eᵀ θ`` are free (``θ = E φ``, ``E (K, P)``: tied or
fixed globals). With the Gauss–Newton blocks of a least-squares cost ``½ ‖r‖²`` (``J`` its
Jacobian): ``V_t = J_tᵀ J_t (k, k)`` local, ``U = J_θᵀ J_θ (K, K)`` global, ``W_t = J_θᵀ J_t
(K, k)`` their coupling, gradients ``g_l (S, k)`` and ``g_θ (K,)``, the normal equations

    [ diag(V_t)   Wᵀ ] [δx]     [g_l]
    [ W           U  ] [δθ] = − [g_θ]

eliminate the local blocks (``δx_t = −V_t⁻¹ (g_l,t + W_tᵀ δθ)``), leaving the reduced
``(K, K)`` system ``A δθ = −b`` with ``A = U − Σ_t W_t V_t⁻¹ W_tᵀ`` (the Schur complement) and
``b = g_θ − Σ_t W_t V_t⁻¹ g_l,t``, solved in the free coordinates ``(Eᵀ A E) δφ = −Eᵀ b``.
Damping (Marquardt): every diagonal entry scaled by ``1 + μ``. Per-frame inverses are
pseudo-inverses (:func:`block_pinv`), so a frame that carries no information in some direction
contributes nothing along it.
"""

from __future__ import annotations

import torch

__all__ = ["block_pinv", "reduced_system", "schur_step"]


def block_pinv(V: torch.Tensor, rtol: float = 1e-10) -> tuple[torch.Tensor, int]:
    """Pseudo-inverse of symmetric positive semi-definite blocks ``V (S, k, k)`` and the number
    of directions dropped. Per block ``V = Σ_j λ_j e_j e_jᵀ`` (``eigh``); directions with
    ``λ_j ≤ rtol · max_j |λ_j|`` carry no information (a frame whose torques see nothing leaves
    the force along its readings' direction free in the parallel model) and get 0 instead of
    ``1/λ_j``: the frame then contributes nothing along them, where ``inv`` (issue 16, item 5)
    raised on a singular block or returned ``~1/eps`` entries that leaked into the reduced
    system through rounding."""
    lam, vec = torch.linalg.eigh(V)
    keep = lam > rtol * lam.abs().amax(-1, keepdim=True).clamp_min(1e-300)
    inv = torch.where(keep, 1.0 / torch.where(keep, lam, torch.ones_like(lam)), torch.zeros_like(lam))
    return (vec * inv.unsqueeze(-2)) @ vec.transpose(-1, -2), int((~keep).sum())


def reduced_system(U: torch.Tensor, W: torch.Tensor, Vinv: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The Schur complement ``A = U − Σ_t W_t V_t⁻¹ W_tᵀ (K, K)`` from ``U (K, K)``, the couplings
    ``W (S, K, k)`` and the local inverses ``Vinv (S, k, k)``; also ``W V⁻¹`` laid out as
    ``(K, S·k)`` (frame-major columns), which :func:`schur_step` reuses for ``b``."""
    S, K, k = W.shape
    WV2 = (W @ Vinv).permute(1, 0, 2).reshape(K, S * k)
    return U - WV2 @ W.permute(1, 0, 2).reshape(K, S * k).T, WV2


def schur_step(V: torch.Tensor, gl: torch.Tensor, U: torch.Tensor, gth: torch.Tensor, W: torch.Tensor,
               E: torch.Tensor, mu: float) -> tuple[torch.Tensor, torch.Tensor]:
    """The damped step ``(δθ (K,), δx (S, k))`` of the normal equations (module docstring) from
    ``V (S, k, k)``, ``g_l (S, k)``, ``U (K, K)``, ``g_θ (K,)``, ``W (S, K, k)``, the free
    parameters' map ``E (K, P)`` and the damping ``μ`` (``μ = 0``: the Gauss–Newton step). A
    relative ``1e-12 · mean diag`` on the reduced system keeps a globally free direction finite."""
    Vd = V + mu * torch.diag_embed(torch.diagonal(V, dim1=-2, dim2=-1))
    Vinv, _ = block_pinv(Vd)
    Ud = U + mu * torch.diag(torch.diagonal(U))
    A, WV2 = reduced_system(Ud, W, Vinv)
    bvec = gth - WV2 @ gl.reshape(-1)
    Ap = E.T @ A @ E
    Ap = Ap + 1e-12 * torch.eye(Ap.shape[0], dtype=torch.float64) * float(torch.diagonal(Ap).mean())
    dphi = -torch.linalg.solve(Ap, E.T @ bvec)
    dglob = E @ dphi
    dx = -(Vinv @ (gl.unsqueeze(-1) + W.transpose(-1, -2) @ dglob.view(1, -1, 1))).squeeze(-1)
    return dglob, dx
