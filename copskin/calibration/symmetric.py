"""A readings' model that any isotropic elastic layer satisfies, whatever its kernel: the
``symmetric`` model of the joint refinement (issue 16, item 2; docs/calibration.md, "The
symmetric readings' model").

**Why.** The joint refinement's two readings' models each assume a kernel: ``cop`` the CoP
mapping's spread, ``parallel`` a response that keeps the load's direction. A real layer does
neither: under a normal press the traction on a plane below an elastic half-space points
*away* from the load (Boussinesq: ``t ∝ (F·d) d``, ``d`` from the load to the sensing point),
so a neighbour one pitch away reads a force tilted ≈ 45° from the load, and a shear load makes
the taxels ahead read compression and those behind tension. What every isotropic layer does
share is symmetry: taxel ``i``'s response to a force ``F`` at a surface point ``p`` is a linear
map ``G_i(p) F`` that is equivariant under rotations about the taxel's normal ``n_i`` and under
reflections through planes containing ``n_i``. With ``d = p_i − p`` and its part in the taxel's
plane ``d∥ = (I − n nᵀ) d``, every such map is a combination of five tensors with coefficients
that depend on the distance only,

    G_i(p) = Σ_j φ_j(‖d‖) [α_j n nᵀ + β_j (I − n nᵀ) + γ_j d∥d∥ᵀ/h² + δ_j d∥nᵀ/h + ε_j n d∥ᵀ/h]

(``h`` the array pitch; ``n nᵀ`` the normal gain, ``I − n nᵀ`` the shear gain at the taxel's
centre, ``d∥nᵀ`` a normal load read radially, ``n d∥ᵀ`` a radial shear read normally,
``d∥d∥ᵀ`` the radial anisotropy of the shear gain; the cross term ``n×d∥`` is odd under the
reflection through the plane of ``n`` and ``d∥``, so it is absent). The radial profiles are
Gaussians ``φ_j(ρ) = exp(−ρ²/(2 w_j² h²))`` of fixed widths ``w_j`` (:data:`WIDTHS`), so the
model is linear in its ``K = 5 J`` coefficients ``c = (α, β, γ, δ, ε)``, which are shared by
all taxels and learned jointly with the rotations — the layer's kernel is not assumed.
Boussinesq's ``(d∥ + h' n)(d∥ + h' n)ᵀ k(ρ)`` (depth ``h'``) and a direction-keeping kernel
``κ(ρ) I`` are both in the span (up to the profiles' fit); the CoP mapping's ``M_i`` is close.

**Fit.** As the other joint models (:mod:`.joint`): per contact frame the force ``f_t`` and
point ``p_t`` (locals), globally the rotations ``R_i`` (left increments ``ω_i``), optionally a
gain per taxel ``s_i`` (``gains="taxel"``: readings ``R_i a = G_i f / s_i``, log gains under a
``N(0, 0.2²)`` prior that fixes their common scale against ``c``), the coefficients ``c`` and
the tare offsets ``b_g``; cost

    Φ = ½ Σ_t ‖(C(p_t) f_t + b_g − τ_t)/σ_τ‖² + ½ Σ_t,i ‖(R_i a_ti − G_i(p_t) f_t / s_i)/σ_f‖²
        + ½ Σ_t (p_t − p⁰_t)ᵀ Π_t (p_t − p⁰_t) + tare prior (+ gain prior)

with the point prior ``Π_t = (I − n nᵀ)/σ∥² + n nᵀ/σ⊥²`` (``n`` the surface normal at the start,
``σ∥`` one pitch in the surface, ``σ⊥`` 0.05 pitch across it: the point stays on the skin),
minimised by Levenberg–Marquardt with the Schur complement (:mod:`.schur`); ``G`` and
``∂(G f)/∂p`` in closed form (:func:`_model_jacobian`), the coefficients' rows through the
basis's product structure (:func:`_linearise`). Start: the given rotations, points ``p⁰`` (the rotation-invariant
estimate), forces with the rotated readings' direction and the torques' magnitude, ``c`` by
linear least squares at that start.

**Torque check on other frames** (:func:`copskin.calibration.joint_stage.symmetric_predict`): each
frame's force direction and point from its readings alone at the fitted ``R``, ``c``, ``s``
(:func:`solve_frames`: Gauss–Newton on the six locals, same point prior), the magnitude from the
torques, as the parallel model's check.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import roma
import torch

from copskin.tactile.surface import idw_normal

from . import joint_model as jm
from .joint import JointConfig, _noise_levels, _tare_groups, _joint_model
from .problem import FitProblem
from .schur import block_pinv, reduced_system, schur_step

__all__ = ["WIDTHS", "TENSORS", "SymmetricResult", "basis_forces", "model_forces", "fit_symmetric",
           "solve_frames", "torque_maps_at"]

#: widths of the radial profiles, in pitches (fixed: the coefficients are learned)
WIDTHS = (0.35, 0.6, 1.0, 1.6)
#: the profiles' polynomial orders in the normal offset ``z = d·n / h`` (0, 1, 2)
Z_ORDERS = 3
TENSORS = ("normal", "shear", "radial-shear", "normal-to-radial", "radial-to-normal")
FD = 1e-6  # m, central-difference step of ∂(G f)/∂p
GAIN_PRIOR = 0.2  # std of the per-taxel log gains
NORMAL_PRIOR_PITCH = 0.05  # std of a point across the surface, pitches


def _geometry(p: torch.Tensor, pos: torch.Tensor, nrm: torch.Tensor, pitch: float, widths=WIDTHS):
    """The loads' geometry about each taxel at points ``p (S, 3)``: the taxel normals ``n (S, N, 3)``
    (expanded), ``d∥/h (S, N, 3)``, ``z = d·n/h (S, N)``, ``d = p_i − p (S, N, 3)`` and the Gaussian
    profiles ``g_j = exp(−‖d‖²/(2 w_j² h²)) (S, N, J)``."""
    d = pos[None] - p[:, None]  # (S, N, 3)
    n = nrm[None].expand_as(d)
    dn = (d * n).sum(-1, keepdim=True)
    dpar = (d - dn * n) / pitch
    z = dn[..., 0] / pitch
    rho2 = (d * d).sum(-1) / pitch ** 2  # (S, N)
    w = torch.as_tensor(widths, dtype=p.dtype)
    g = torch.exp(-rho2[..., None] / (2 * w * w))  # (S, N, J)
    return n, dpar, z, d, g, w


def _tensors(n: torch.Tensor, dpar: torch.Tensor, f: torch.Tensor) -> torch.Tensor:
    """The five tensors applied to forces ``f (S, 3)``: ``T (S, N, 3, 5)`` = ``[n (n·f), f − n (n·f),
    d∥ (d∥·f), d∥ (n·f), n (d∥·f)]`` (``d∥`` in pitches)."""
    fb = f[:, None, :]
    nf = (n * fb).sum(-1, keepdim=True)
    df = (dpar * fb).sum(-1, keepdim=True)
    return torch.stack([n * nf, fb - n * nf, dpar * df, dpar * nf, n * df], -1)


def _parts(p: torch.Tensor, f: torch.Tensor, pos: torch.Tensor, nrm: torch.Tensor, pitch: float, widths=WIDTHS):
    """The five tensors applied to ``f`` ``T (S, N, 3, 5)`` and the profiles ``φ (S, N, P)``
    (``P = J Z``) at points ``p``: ``G f = Σ_a T_a Σ_j c_aj φ_j``."""
    n, dpar, z, _, g, _ = _geometry(p, pos, nrm, pitch, widths)
    phi = torch.cat([g * z[..., None] ** k for k in range(Z_ORDERS)], -1)  # (S, N, J Z): off the plane to 2nd order
    return _tensors(n, dpar, f), phi


def basis_forces(p: torch.Tensor, f: torch.Tensor, pos: torch.Tensor, nrm: torch.Tensor, pitch: float,
                 widths=WIDTHS) -> torch.Tensor:
    """``B (S, N, 3, K)``: column ``k`` is the sensor-frame reading of each taxel under basis map
    ``k`` (module docstring: tensor-major, profile-minor, ``K = 5 J Z``) for forces ``f (S, 3)`` at
    points ``p (S, 3)``; ``pos``, ``nrm (N, 3)`` the taxels' surface points and inward normals."""
    t, phi = _parts(p, f, pos, nrm, pitch, widths)
    return (t[..., :, None] * phi[:, :, None, None, :]).flatten(-2)  # (S, N, 3, K)


def model_forces(p, f, coef, ls, pos, nrm, pitch, widths=WIDTHS) -> torch.Tensor:
    """``G_i(p_t) f_t / s_i (S, N, 3)`` for coefficients ``coef (K,)`` and log gains ``ls (N,)``."""
    t, phi = _parts(p, f, pos, nrm, pitch, widths)
    prof = phi @ coef.reshape(5, -1).T  # (S, N, 5): each tensor's combined profile
    return (t * prof[:, :, None, :]).sum(-1) * torch.exp(-ls)[None, :, None]


class _Data:
    """The fixed data: the joint model's (readings, torques, torque basis, tare), the taxels'
    geometry and pitch, and the point prior's precision ``Π (S, 3, 3)`` about ``p⁰``."""

    def __init__(self, problem: FitProblem, cfg: JointConfig, st: float, sf: float, p0: torch.Tensor | None = None):
        arr = problem.array
        self.m = _joint_model(problem, JointConfig(**{**cfg.to_dict(), "model": "cop"}), st, sf)
        if p0 is not None:
            self.m = self.m._replace(p0=p0)
        self.pitch = float(arr.pitch)
        self.pos, self.nrm = self.m.pos, self.m.nrm
        self.Pi = _point_precision(self.m.p0, self.pos, self.nrm, self.pitch, cfg.point_prior_pitch)


def _point_precision(p0, pos, nrm, pitch, prior_pitch):
    n = idw_normal(p0, pos, nrm, 1e-7)
    nn = n[:, :, None] * n[:, None, :]
    eye = torch.eye(3, dtype=torch.float64)
    return (eye - nn) / (prior_pitch * pitch) ** 2 + nn / (NORMAL_PRIOR_PITCH * pitch) ** 2


@dataclass
class SymmetricResult:
    """The fit: ``rotations (N, 3, 3)``, ``gains (N,)`` (``s_i``), coefficients ``coef (K,)``,
    per-frame ``forces``/``points (S, 3)``, cost per accepted iteration, noise levels, RMS torque
    and reading residuals, reduced χ², ``angle_std_deg (N,)``, tare offsets ``(G, 4)`` or ``None``."""

    rotations: torch.Tensor
    gains: torch.Tensor
    coef: torch.Tensor
    forces: torch.Tensor
    points: torch.Tensor
    cost: list
    tau_noise: float
    taxel_noise: float
    rms_tau: float
    rms_taxel: float
    chi2: float
    angle_std_deg: np.ndarray
    iterations: int
    tare_offset: np.ndarray | None = None
    tare_note: str = ""


def _residuals(D: _Data, R, ls, coef, f, p, b):
    m = D.m
    rt, C = jm.torque_residuals(m, f, p, b)
    u = torch.einsum("nij,snj->sni", R, m.a)
    mod = model_forces(p, f, coef, ls, D.pos, D.nrm, D.pitch)
    return rt, (u - mod) / m.sf, C, u, mod


def _cost(D: _Data, rt, rf, p, ls, b, gains: bool) -> float:
    dp = p - D.m.p0
    c = (rt * rt).sum() + (rf * rf).sum() + torch.einsum("si,sij,sj->", dp, D.Pi, dp)
    if gains:
        c = c + ((ls / GAIN_PRIOR) ** 2).sum()
    if D.m.tare.G:
        c = c + ((b / D.m.tare.sb[:, None]) ** 2).sum()
    return 0.5 * float(c)


def _model_jacobian(p, f, coef, ls, pos, nrm, pitch, widths=WIDTHS) -> torch.Tensor:
    """``(S, N, 3, 6)``: ``[G/s, ∂(G f/s)/∂p]``, the model readings' derivative in each frame's
    force and point, in closed form from one evaluation of the geometry.

    With ``d = p_i − p``, ``h`` the pitch, ``P = I − n nᵀ``, ``d∥ = P d / h``, ``z = d·n/h``, the
    profiles' combinations ``π_a = Σ_q c_aq φ_q`` (``φ = g_j z^k``, ``g_j = exp(−‖d‖²/(2w_j²h²))``)
    and the five tensors ``T_a`` of :func:`_tensors`:

    * ``G = π_0 n nᵀ + π_1 P + π_2 d∥d∥ᵀ + π_3 d∥nᵀ + π_4 n d∥ᵀ`` (the readings are linear in ``f``);
    * ``∂d/∂p = −I``, so ``∂g_j/∂p = g_j d/(w_j²h²)``, ``∂z/∂p = −n/h``, ``∂d∥/∂p = −P/h`` and
      ``∂π_a/∂p = A_a d − B_a n`` with ``A_a = Σ_jk c_a,kj z^k g_j/(w_j²h²)``,
      ``B_a = Σ_jk c_a,kj k z^(k−1) g_j / h``;
    * ``∂(G f)/∂p = Σ_a T_a ∂π_aᵀ + π_2 ∂(d∥ (d∥·f)) + π_3 ∂d∥ (n·f) + π_4 n ∂(d∥·f)
      = (T A) dᵀ − (T B) nᵀ − (π_2 (d∥·f) + π_3 (n·f)) P/h − (π_2 d∥ + π_4 n)(P f)ᵀ/h``
      (``T A = Σ_a T_a A_a``, ``(S, N, 3)``),

    all divided by the taxel's gain ``s_i = exp(ls_i)``. It replaced central differences of
    :func:`model_forces` (kept as :func:`_model_jacobian_fd`: nine evaluations of the geometry per
    call, about two thirds of the symmetric candidates' time before; the two agree to the
    differences' own error, which falls as the step squared, 3e-8 relative at the 1 µm step:
    ``tests/calibration/test_symmetric_cost.py``)."""
    return _jacobian_parts(p, f, coef, ls, pos, nrm, pitch, widths)[0]


def _jacobian_parts(p, f, coef, ls, pos, nrm, pitch, widths=WIDTHS):
    """:func:`_model_jacobian` ``(S, N, 3, 6)`` with the tensors ``T (S, N, 3, 5)`` and profiles
    ``φ (S, N, P)`` it was built from (:func:`_parts`; the fit's coefficient rows reuse them).
    Written as ``G = π_1 I + (π_0 − π_1) n nᵀ + d∥ (π_2 d∥ + π_3 n)ᵀ + π_4 n d∥ᵀ`` and
    ``∂(G f)/∂p = (T A) dᵀ − (T B − c n) nᵀ − c I − (π_2 d∥ + π_4 n)(P f)ᵀ/h`` with
    ``c = (π_2 (d∥·f) + π_3 (n·f))/h`` (the expansion of ``P = I − n nᵀ``), the gain folded into
    ``π``, ``A``, ``B``."""
    n, dpar, z, d, g, w = _geometry(p, pos, nrm, pitch, widths)
    zc = z[..., None]
    phi = torch.cat([g * zc ** k for k in range(Z_ORDERS)], -1)  # (S, N, P), as in _parts
    cm = coef.reshape(5, -1).T  # (P, 5)
    gain = torch.exp(-ls)[None, :, None]  # 1/s_i
    prof = (phi @ cm) * gain  # (S, N, 5): π_a / s_i
    iw = (1.0 / (w * w * pitch ** 2)).repeat(Z_ORDERS)  # (P,): 1/(w_j² h²) per profile
    A = ((phi * iw) @ cm) * gain
    dz = torch.cat([torch.zeros_like(g)] + [k * g * zc ** (k - 1) for k in range(1, Z_ORDERS)], -1) / pitch
    B = (dz @ cm) * gain
    T = _tensors(n, dpar, f)  # (S, N, 3, 5)
    p0, p1, p2, p3, p4 = (prof[..., a, None] for a in range(5))  # (S, N, 1) each
    eye = torch.eye(3, dtype=p.dtype)
    nnT = nrm[:, :, None] * nrm[:, None, :]  # (N, 3, 3): the taxels' own, constant
    v = p2 * dpar + p3 * n
    G = p1[..., None] * eye + (p0 - p1)[..., None] * nnT + dpar[..., :, None] * v[..., None, :] \
        + (p4 * n)[..., :, None] * dpar[..., None, :]
    fb = f[:, None, :]
    nf = (n * fb).sum(-1, keepdim=True)
    df = (dpar * fb).sum(-1, keepdim=True)
    Pf = (fb - n * nf) / pitch  # P f / h (S, N, 3)
    c = (p2 * df + p3 * nf) / pitch  # (S, N, 1)
    TA = (T @ A[..., None])[..., 0]  # Σ_a T_a A_a (S, N, 3)
    TB = (T @ B[..., None])[..., 0]
    Jp = TA[..., :, None] * d[..., None, :] - (TB - c * n)[..., :, None] * n[..., None, :] - c[..., None] * eye \
        - (p2 * dpar + p4 * n)[..., :, None] * Pf[..., None, :]
    return torch.cat([G, Jp], -1), T, phi


def _model_jacobian_fd(p, f, coef, ls, pos, nrm, pitch) -> torch.Tensor:
    """``(S, N, 3, 6)``: :func:`_model_jacobian` by evaluating the model: ``G`` at unit forces and
    ``∂(G f)/∂p`` by central differences (step :data:`FD`) — the reference the closed form is
    checked against."""
    S = f.shape[0]
    eye = torch.eye(3, dtype=torch.float64)
    cols = [model_forces(p, eye[k].expand(S, 3), coef, ls, pos, nrm, pitch) for k in range(3)]
    for k in range(3):
        e = torch.zeros(3, dtype=torch.float64)
        e[k] = FD
        cols.append((model_forces(p + e, f, coef, ls, pos, nrm, pitch)
                     - model_forces(p - e, f, coef, ls, pos, nrm, pitch)) / (2 * FD))
    return torch.stack(cols, -1)


def _linearise(D: _Data, R, ls, coef, f, p, b, gains: bool, res=None):
    """The Gauss–Newton blocks (:mod:`.schur`) with the globals laid out per taxel ``(ω_i, log
    s_i)`` (``4N``), then the coefficients (``K``), then the tare offsets (``4G``). ``res``: the
    :func:`_residuals` at this state when already computed (the fit's accepted trial step).

    The coefficients' rows ``J_c = −B/(s_i σ_f)`` have the basis's product structure
    ``B_{tna,(a',q)} = T_{tn,a a'} φ_{tn,q}`` (tensor ``a'``, profile ``q``), so their products
    with the other rows are formed from ``Tᵀ J (S, N, 5, ·)`` and the weighted profiles
    ``φ_q/(s_i σ_f)`` rather than from ``J_c (S, N, 3, K)`` itself, which only ``J_cᵀ J_c``
    uses."""
    m = D.m
    rt, rf, C, u, mod = res if res is not None else _residuals(D, R, ls, coef, f, p, b)
    S, N = rf.shape[:2]
    K = coef.shape[0]
    Jm, T, phi = _jacobian_parts(p, f, coef, ls, D.pos, D.nrm, D.pitch)
    Jt = jm.torque_rows(m, C, f)  # (S, 4, 6)
    Jf = -Jm / m.sf  # (S, N, 3, 6): −[G/s, ∂(G f/s)/∂p] / σ_f
    Jg = torch.cat([-jm.skew(u), mod.unsqueeze(-1)], -1) / m.sf  # (S, N, 3, 4): ∂r/∂ℓ_i = +G f/s/σ_f
    phw = phi * (-torch.exp(-ls) / m.sf)[None, :, None]  # (S, N, P): J_c = T ⊗ phw
    P = phi.shape[-1]
    Jf2 = Jf.reshape(S, 3 * N, 6)
    V = Jt.transpose(-1, -2) @ Jt + Jf2.transpose(-1, -2) @ Jf2
    V[:, 3:, 3:] += D.Pi
    gl = (Jt.transpose(-1, -2) @ rt.unsqueeze(-1) + Jf2.transpose(-1, -2) @ rf.reshape(S, 3 * N, 1)).squeeze(-1)
    gl[:, 3:] += torch.einsum("sij,sj->si", D.Pi, p - m.p0)
    Ut = torch.einsum("snai,snaj->nij", Jg, Jg)  # (N, 4, 4)
    Jc2 = (T[..., :, None] * phw[:, :, None, None, :]).reshape(-1, K)  # (S N 3, K), tensor-major
    Ucc = Jc2.T @ Jc2  # (K, K)
    Tt = T.transpose(-1, -2)  # (S, N, 5, 3)
    Uct = torch.einsum("snq,sntj->ntqj", phw, Tt @ Jg).reshape(N, K, 4)  # Σ_s,a J_c J_g per taxel
    gt = torch.einsum("snai,sna->ni", Jg, rf)
    gc = torch.einsum("snq,snt->tq", phw, (Tt @ rf.unsqueeze(-1))[..., 0]).reshape(K)
    if gains:
        Ut[:, 3, 3] += 1.0 / GAIN_PRIOR ** 2
        gt[:, 3] += ls / GAIN_PRIOR ** 2
    nt = 4 * N
    U = torch.zeros(nt + K, nt + K, dtype=torch.float64)
    U[:nt, :nt] = torch.block_diag(*Ut)
    U[nt:, nt:] = Ucc
    U[nt:, :nt] = Uct.permute(1, 0, 2).reshape(K, nt)
    U[:nt, nt:] = U[nt:, :nt].T
    gth = torch.cat([gt.reshape(-1), gc])
    Wt = torch.einsum("snai,snaj->snij", Jg, Jf).reshape(S, nt, 6)
    Wc = torch.einsum("snq,sntk->stqk", phw, Tt @ Jf).reshape(S, K, 6)
    W = torch.cat([Wt, Wc], 1)
    if m.tare.G:
        Ub, gb, Wb = jm.tare_blocks(m, Jt, rt, b)
        U, gth, W = torch.block_diag(U, Ub), torch.cat([gth, gb]), torch.cat([W, Wb], 1)
    return V, gl, U, gth, W, (rt, rf)


def _param_map(N: int, K: int, G: int, gains: bool) -> torch.Tensor:
    cols = []
    eye = torch.eye(4 * N + K + 4 * G, dtype=torch.float64)
    for i in range(N):
        cols += [4 * i, 4 * i + 1, 4 * i + 2] + ([4 * i + 3] if gains else [])
    cols += list(range(4 * N, 4 * N + K + 4 * G))
    return eye[:, cols]


def _start(D: _Data, R: torch.Tensor):
    """Forces: the rotated readings' direction with the torques' least-squares magnitude;
    coefficients: linear least squares of the readings at that start (module docstring)."""
    m = D.m
    u = torch.einsum("nij,snj->sni", R, m.a)
    u_sum = u.sum(1)
    d = u_sum / u_sum.norm(dim=-1, keepdim=True).clamp_min(1e-300)
    mag = jm.magnitudes_along(m.C0, u_sum, m.tau)[0].clamp_min(0.05)
    f = mag[:, None] * d
    B = basis_forces(m.p0, f, D.pos, D.nrm, D.pitch)
    K = B.shape[-1]
    A = B.reshape(-1, K)
    AtA = A.T @ A
    coef = torch.linalg.solve(AtA + 1e-9 * torch.trace(AtA) / K * torch.eye(K, dtype=torch.float64), A.T @ u.reshape(-1))
    return f, coef


def fit_symmetric(problem: FitProblem, rotations: torch.Tensor, cfg: JointConfig | None = None,
                  gains: bool = False) -> SymmetricResult:
    """Maximum-likelihood fit of the symmetric model from ``rotations (N, 3, 3)`` (module
    docstring). ``cfg``: iterations, damping, tolerance, noise levels, tare (the joint model's
    options; ``gains``, ``model`` and ``sigma_per_pitch`` are not used)."""
    cfg = cfg or JointConfig()
    st, sf = _noise_levels(problem, cfg)
    D = _Data(problem, cfg, st, sf)
    m = D.m
    N = m.a.shape[1]
    R = rotations.detach().clone().to(torch.float64)
    f, coef = _start(D, R)
    K = coef.shape[0]
    ls = torch.zeros(N, dtype=torch.float64)
    p = m.p0.clone()
    b = torch.zeros(m.tare.G, 4, dtype=torch.float64)
    E = _param_map(N, K, m.tare.G, gains)
    res = _residuals(D, R, ls, coef, f, p, b)
    rt, rf = res[:2]
    cost = [_cost(D, rt, rf, p, ls, b, gains)]
    mu, its = float(cfg.damping), 0
    for its in range(1, int(cfg.iterations) + 1):
        V, gl, U, gth, W, _ = _linearise(D, R, ls, coef, f, p, b, gains, res)
        accepted = False
        for _ in range(12):
            dglob, dx = schur_step(V, gl, U, gth, W, E, mu)
            dth = dglob[:4 * N].reshape(N, 4)
            new = (roma.rotvec_to_rotmat(dth[:, :3]) @ R, ls + dth[:, 3], coef + dglob[4 * N:4 * N + K],
                   f + dx[:, :3], p + dx[:, 3:], b + dglob[4 * N + K:].reshape(-1, 4))
            res_n = _residuals(D, *new)
            rt_n, rf_n = res_n[:2]
            c_new = _cost(D, rt_n, rf_n, new[4], new[1], new[5], gains)
            if math.isfinite(c_new) and c_new < cost[-1]:
                accepted = True
                break
            mu *= 4.0
        if not accepted:
            break
        rel = (cost[-1] - c_new) / max(cost[-1], 1e-300)
        R, ls, coef, f, p, b = new
        rt, rf, res = rt_n, rf_n, res_n
        cost.append(c_new)
        mu = max(mu / 3.0, 1e-9)
        if rel < cfg.tol:
            break
    tare_note = m.tare.note
    if m.tare.G and float((b / m.tare.sb[:, None]).abs().max()) > float(cfg.tare_bound):
        ratio = float((b / m.tare.sb[:, None]).abs().max())
        bound = float(cfg.tare_bound) * m.tare.sb[:, None]
        b_fix = torch.maximum(torch.minimum(b, bound), -bound)
        shifted = FitProblem(**{**problem.__dict__, "tau": problem.tau - b_fix[m.tare.grp]})
        out = fit_symmetric(shifted, rotations, JointConfig(**{**cfg.to_dict(), "tare": False, "tau_noise": float(st),
                                                                "taxel_noise": float(sf)}), gains)
        out.tare_offset = b_fix.numpy()
        out.tare_note = (f"bounded: the estimate reached {ratio:.1f}x its prior std (sigma_tau/sqrt(n_g)); clipped "
                         f"to {cfg.tare_bound:g}x and the rest refitted with it fixed")
        return out
    S = m.a.shape[0]
    dof = max(rt.numel() + rf.numel() + 3 * S + 4 * m.tare.G - 6 * S - E.shape[1], 1)
    chi2 = 2.0 * cost[-1] / dof
    V, _, U, _, W, _ = _linearise(D, R, ls, coef, f, p, b, gains, res)
    Vinv, _ = block_pinv(V)
    A, _ = reduced_system(U, W, Vinv)
    cov = torch.linalg.pinv(E.T @ A @ E, hermitian=True) * chi2
    per = 4 if gains else 3
    blocks = torch.stack([cov[per * i:per * i + 3, per * i:per * i + 3] for i in range(N)])
    std = np.degrees(np.sqrt(np.clip(torch.linalg.eigvalsh(blocks)[:, -1].numpy(), 0.0, None)))
    return SymmetricResult(rotations=R, gains=ls.exp(), coef=coef, forces=f, points=p, cost=cost, tau_noise=float(st),
                           taxel_noise=float(sf), rms_tau=float(torch.sqrt((rt * rt).mean())) * float(st),
                           rms_taxel=float(torch.sqrt((rf * rf).mean())) * float(sf), chi2=chi2, angle_std_deg=std,
                           iterations=its, tare_offset=b.numpy() if m.tare.G else None, tare_note=tare_note)


def solve_frames(problem: FitProblem, rotations, coef, gains, taxel_noise: float, iterations: int = 15,
                 point_prior_pitch: float = 1.0):
    """Each frame's force and point from its readings alone: ``argmin_{f,p} Σ_i ‖(R_i a_ti − G_i(p) f/s_i)/σ_f‖²
    + prior`` (the fit's point prior), Gauss–Newton with per-frame damping. Returns ``(f, p)`` (S, 3)."""
    R = torch.as_tensor(np.asarray(rotations), dtype=torch.float64)
    coef = torch.as_tensor(np.asarray(coef), dtype=torch.float64)
    ls = -torch.log(torch.as_tensor(np.asarray(gains), dtype=torch.float64))
    arr = problem.array
    pos, nrm = arr.geometry(torch.float64)
    pitch = float(arr.pitch)
    p0 = problem.points.clone()
    Pi = _point_precision(p0, pos, nrm, pitch, point_prior_pitch) * taxel_noise ** 2
    u = torch.einsum("nij,snj->sni", R, problem.forces_t)
    S = u.shape[0]
    eye = torch.eye(3, dtype=torch.float64)
    G = torch.stack([model_forces(p0, eye[k].expand(S, 3), coef, ls, pos, nrm, pitch) for k in range(3)], -1)
    GG = torch.einsum("snai,snaj->sij", G, G)
    f = torch.linalg.solve(GG + 1e-12 * eye, torch.einsum("snai,sna->si", G, u))
    p = p0.clone()

    def cost(f, p):
        r = u - model_forces(p, f, coef, ls, pos, nrm, pitch)
        dp = p - p0
        return (r * r).sum((1, 2)) + torch.einsum("si,sij,sj->s", dp, Pi, dp), r

    c, r = cost(f, p)
    mu = torch.full((S,), 1e-3, dtype=torch.float64)
    for _ in range(int(iterations)):
        J = _model_jacobian(p, f, coef, ls, pos, nrm, pitch)  # (S, N, 3, 6): ∂model/∂x
        H = torch.einsum("snai,snaj->sij", J, J)
        g = torch.einsum("snai,sna->si", J, r)
        H[:, 3:, 3:] += Pi
        g[:, 3:] -= torch.einsum("sij,sj->si", Pi, p - p0)
        Hd = H + mu[:, None, None] * torch.diag_embed(torch.diagonal(H, dim1=-2, dim2=-1))
        dx = torch.linalg.solve(Hd + 1e-30 * torch.eye(6, dtype=torch.float64), g.unsqueeze(-1)).squeeze(-1)
        f_n, p_n = f + dx[:, :3], p + dx[:, 3:]
        c_n, r_n = cost(f_n, p_n)
        ok = c_n < c
        f = torch.where(ok[:, None], f_n, f)
        p = torch.where(ok[:, None], p_n, p)
        r = torch.where(ok[:, None, None], r_n, r)
        c = torch.where(ok, c_n, c)
        mu = torch.where(ok, (mu / 3).clamp_min(1e-9), mu * 4)
    return f, p


def torque_maps_at(problem: FitProblem, points: torch.Tensor) -> torch.Tensor:
    """``C (S, 4, 3)``: the hand model's torque maps at ``points (S, 3)`` (the problem's own maps,
    at its points, when it has no hand model)."""
    if problem.kinematics is not None and problem.q is not None:
        return torch.from_numpy(problem.kinematics.torque_maps(problem.q, points.detach().numpy()))
    return problem.torque_maps
