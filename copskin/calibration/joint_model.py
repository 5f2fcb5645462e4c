"""The joint (errors-in-variables) model of :mod:`copskin.calibration.joint`: its fixed data, its
unknowns, the whitened residuals and cost ``Φ``, and the Gauss–Newton blocks that
:mod:`copskin.calibration.schur` solves. Shapes: ``S`` contact frames, ``N`` taxels, ``G`` tare
groups; everything in the module's sensor frame ``S`` unless named (readings ``a`` in the taxel
frames, torques in joint space). Per frame the local unknowns are ``x_t = (f_t, p_t) ∈ R⁶``; the
globals per taxel ``θ_i = (ω_i, log s_i)`` (``ω_i`` a left rotation increment), then the tare
offsets ``b_g ∈ R⁴``. See the :mod:`copskin.calibration.joint` docstring for the model and cost.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import roma
import torch

from copskin.tactile.spread import apply_m, spread_model

from .problem import FitProblem

__all__ = ["Tare", "JointModel", "State", "Residuals", "torque_basis", "magnitudes_along", "residuals", "cost", "linearise",
           "apply_step", "torque_residuals", "parallel_residuals", "cop_residuals", "torque_rows", "cop_rows",
           "parallel_rows", "gauss_newton_blocks", "tare_blocks", "skew"]

FD = 1e-6  # m, central-difference step of ∂M f/∂p


class Tare(NamedTuple):
    """The tare correction's groups (module docstring, **Tare correction**): ``G`` groups (0:
    no correction, ``note`` says why), ``grp (S,)`` each contact frame's group, ``sb (G,)`` each
    offset's prior std ``σ_τ/√n_g`` (N·m), ``onehot (S, G)`` the frame–group incidence."""

    G: int = 0
    note: str = ""
    grp: torch.Tensor | None = None
    sb: torch.Tensor | None = None
    onehot: torch.Tensor | None = None


class JointModel(NamedTuple):
    """The fixed data of the cost ``Φ`` (module docstring), sensor frame unless named: raw
    readings ``a (S, N, 3)`` (taxel frames, N), tared torques ``tau (S, 4)`` (N·m), the points'
    start ``p0 (S, 3)`` (m) with the torque basis about it ``C0 (S, 4, 3)``, ``D (S, 3, 4, 3)``
    (:func:`torque_basis`), the taxels' ``pos``, ``nrm (N, 3)``, the mapping's spread ``sigma
    (S,)`` and surface offset ``delta`` (m), the noise levels ``st`` (``σ_τ``, N·m) and ``sf``
    (``σ_f``, N), the point prior's std ``sp`` (``σ_p``, m), the readings' model (``parallel``)
    and the tare groups."""

    a: torch.Tensor
    tau: torch.Tensor
    p0: torch.Tensor
    C0: torch.Tensor
    D: torch.Tensor
    pos: torch.Tensor
    nrm: torch.Tensor
    sigma: torch.Tensor
    delta: float
    st: float
    sf: float
    sp: float
    parallel: bool
    tare: Tare


class State(NamedTuple):
    """The unknowns: rotations ``R (N, 3, 3)`` (taxel → sensor frame), log gains ``ls (N,)``,
    per-frame forces ``f (S, 3)`` (N) and points ``p (S, 3)`` (m), tare offsets ``b (G, 4)`` (N·m)."""

    R: torch.Tensor
    ls: torch.Tensor
    f: torch.Tensor
    p: torch.Tensor
    b: torch.Tensor


class Residuals(NamedTuple):
    """Whitened residuals ``rt (S, 4)`` (torques, ``/σ_τ``) and ``rf (S, N, 3)`` (readings,
    ``/σ_f``) with what their Jacobians reuse: ``C (S, 4, 3)`` = ``C(p_t)``, the rotated readings
    ``u (S, N, 3)`` = ``R_i a_ti``, and for the CoP model the spread ``(w, b, n)`` of
    :func:`copskin.tactile.spread.spread_model` with ``w`` already divided by the gains (``None``
    for the parallel model)."""

    rt: torch.Tensor
    rf: torch.Tensor
    C: torch.Tensor
    u: torch.Tensor
    wbn: tuple | None


def torque_basis(problem: FitProblem, p0: torch.Tensor):
    """``C₀ (S, 4, 3)`` at ``p0`` and ``D (S, 3, 4, 3)``: ``C(p) = C₀ + Σ_k (p − p₀)_k D_k``."""
    kin, q = problem.kinematics, problem.q
    if kin is None or q is None:
        raise ValueError("refine_joint problem: needs the hand kinematics and joint angles (use prepare())")
    h = 0.01
    p = p0.detach().numpy()
    C0 = kin.torque_maps(q, p)
    D = np.stack([(kin.torque_maps(q, p + h * np.eye(3)[k]) - C0) / h for k in range(3)], 1)
    return torch.from_numpy(C0), torch.from_numpy(D)


def magnitudes_along(C: torch.Tensor, f: torch.Tensor, tau: torch.Tensor):
    """Each frame's least-squares force magnitude along the direction of ``f (S, 3)``:
    ``d_t = f_t / ‖f_t‖``, ``v_t = C_t d_t`` (``C (S, 4, 3)``: torque per newton), ``m_t = v_t·τ_t /
    ‖v_t‖²``. Returns ``(m (S,), v (S, 4))``; ``m_t v_t`` is the torque it predicts."""
    d = f / f.norm(dim=-1, keepdim=True).clamp_min(1e-300)
    v = torch.einsum("tkj,tj->tk", C, d)
    return (v * tau).sum(-1) / (v * v).sum(-1).clamp_min(1e-300), v


def skew(u: torch.Tensor) -> torch.Tensor:
    """``[u]× (..., 3, 3)``."""
    z = torch.zeros_like(u[..., 0])
    return torch.stack([torch.stack([z, -u[..., 2], u[..., 1]], -1),
                        torch.stack([u[..., 2], z, -u[..., 0]], -1),
                        torch.stack([-u[..., 1], u[..., 0], z], -1)], -2)


def torque_residuals(m: JointModel, f: torch.Tensor, p: torch.Tensor, b: torch.Tensor):
    """``(r_τ (S, 4), C (S, 4, 3))``: ``r_τ,t = (C(p_t) f_t + b_g(t) − τ_t)/σ_τ`` with
    ``C(p) = C₀ + Σ_k (p − p₀)_k D_k`` (base-frame torques of a sensor-frame force)."""
    C = m.C0 + torch.einsum("sk,skij->sij", p - m.p0, m.D)
    rt = torch.einsum("sij,sj->si", C, f) - m.tau
    if m.tare.G:
        rt = rt + b[m.tare.grp]
    return rt / m.st, C


def parallel_residuals(u: torch.Tensor, f: torch.Tensor, sf: float) -> torch.Tensor:
    """The parallel model's reading residuals ``(S, N, 3)``: the part of each rotated reading
    ``u_ti = R_i a_ti`` across the force direction ``d_t = f_t/‖f_t‖``, ``(I − d dᵀ) u_ti / σ_f``."""
    d = f / f.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    return (u - (u * d.unsqueeze(1)).sum(-1, keepdim=True) * d.unsqueeze(1)) / sf


def cop_residuals(m: JointModel, ls: torch.Tensor, f: torch.Tensor, p: torch.Tensor, u: torch.Tensor):
    """The CoP model's reading residuals ``(R_i a_ti − M_i(p_t) f_t / s_i)/σ_f (S, N, 3)`` and the
    spread ``(w / s, b, n)`` at ``p``; the gain divides the model, not the readings, so the noise
    stays ``σ_f``."""
    w, bdir, n = spread_model(p, m.pos, m.nrm, m.sigma, m.delta)
    w = w * torch.exp(-ls)
    return (u - apply_m(w, bdir, n, f)) / m.sf, (w, bdir, n)


def residuals(m: JointModel, s: State) -> Residuals:
    """All whitened residuals at ``s`` (the prior's are in :func:`cost`)."""
    rt, C = torque_residuals(m, s.f, s.p, s.b)
    u = torch.einsum("nij,snj->sni", s.R, m.a)
    if m.parallel:
        return Residuals(rt, parallel_residuals(u, s.f, m.sf), C, u, None)
    rf, wbn = cop_residuals(m, s.ls, s.f, s.p, u)
    return Residuals(rt, rf, C, u, wbn)


def cost(m: JointModel, r: Residuals, s: State) -> float:
    """``Φ = ½ (‖r_τ‖² + ‖r_f‖² + ‖(p − p₀)/σ_p‖² + Σ_g ‖b_g/σ_b,g‖²)``."""
    rp = (s.p - m.p0) / m.sp
    c = (r.rt * r.rt).sum() + (r.rf * r.rf).sum() + (rp * rp).sum()
    if m.tare.G:
        c = c + ((s.b / m.tare.sb[:, None]) ** 2).sum()
    return 0.5 * float(c)


def torque_rows(m: JointModel, C: torch.Tensor, f: torch.Tensor) -> torch.Tensor:
    """Local Jacobian of ``r_τ`` ``(S, 4, 6)`` in ``(f_t, p_t)``: ``[C(p_t), Σ_k D_k f_t e_kᵀ] / σ_τ``."""
    return torch.cat([C, torch.einsum("skij,sj->sik", m.D, f)], -1) / m.st


def cop_rows(m: JointModel, ls, f, p, rf, u, wbn):
    """Taxel rows of the CoP model: local ``(S, N, 3, 6)`` in ``(f_t, p_t)`` —
    ``−[M_i(p_t), ∂(M_i f_t)/∂p / s_i] / σ_f`` (``∂/∂p`` by central differences, step ``FD``) —
    and global ``(S, N, 3, 4)`` in ``(ω_i, log s_i)`` — ``[−[u_ti]×, M_i f_t / s_i] / σ_f``."""
    w, b, n = wbn
    eye3 = torch.eye(3, dtype=torch.float64)
    nn = n[:, :, None] * n[:, None, :]
    M = w[..., None, None] * (b[..., :, None] * n[:, None, None, :] + eye3 - nn[:, None])
    dm = []
    for k in range(3):
        e = torch.zeros(3, dtype=torch.float64)
        e[k] = FD
        dm.append((apply_m(*spread_model(p + e, m.pos, m.nrm, m.sigma, m.delta), f)
                   - apply_m(*spread_model(p - e, m.pos, m.nrm, m.sigma, m.delta), f)) / (2 * FD))
    g = torch.exp(-ls)[None, :, None, None]  # wbn's w already carries it; the differences not
    Jf = -torch.cat([M, g * torch.stack(dm, -1)], -1) / m.sf
    Jg = torch.cat([-skew(u), (u - m.sf * rf).unsqueeze(-1)], -1) / m.sf  # ∂r/∂ℓ = +M f / s
    return Jf, Jg


def parallel_rows(m: JointModel, f: torch.Tensor, u: torch.Tensor):
    """Taxel rows of the parallel model, ``r = P u / σ_f`` with ``P = I − d dᵀ``, ``d = f/‖f‖``:
    local ``(S, N, 3, 6)`` — ``∂r/∂f = −((d·u) P + d (Pu)ᵀ) / (‖f‖ σ_f)``, nothing in ``p`` —
    and global ``(S, N, 3, 4)`` — ``∂r/∂ω = −P [u]× / σ_f``, nothing in the gain."""
    S, N = u.shape[:2]
    eye3 = torch.eye(3, dtype=torch.float64)
    fn = f.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    d = f / fn
    P = eye3 - d[:, :, None] * d[:, None, :]  # (S, 3, 3)
    du = (u * d.unsqueeze(1)).sum(-1)  # (S, N)
    uP = torch.einsum("sna,sab->snb", u, P)  # uᵀP
    dF = -(du[..., None, None] * P.unsqueeze(1) + d[:, None, :, None] * uP.unsqueeze(-2)) / fn[:, :, None, None]
    Jf = torch.cat([dF, torch.zeros(S, N, 3, 3, dtype=torch.float64)], -1) / m.sf
    Jg = torch.cat([-torch.einsum("sab,snbc->snac", P, skew(u)),
                    torch.zeros(S, N, 3, 1, dtype=torch.float64)], -1) / m.sf
    return Jf, Jg


def gauss_newton_blocks(Jt, Jf, Jg, rt, rf):
    """The Gauss–Newton blocks of the data terms (:mod:`.schur`) from the local torque rows
    ``Jt (S, 4, 6)``, local taxel rows ``Jf (S, N, 3, 6)``, global taxel rows ``Jg (S, N, 3, 4)``
    (taxel ``i``'s rows see only its own ``θ_i``) and the residuals ``rt (S, 4)``, ``rf (S, N, 3)``:
    ``V_t = Jtᵀ Jt + Jfᵀ Jf (S, 6, 6)``, ``g_l (S, 6)``, per-taxel ``U_i = Σ_t Jg_tiᵀ Jg_ti
    (N, 4, 4)``, ``g_θ (N, 4)``, and ``W (S, 4N, 6)`` with ``W_t[i] = Jg_tiᵀ Jf_ti``."""
    S, N = rf.shape[:2]
    Jf2 = Jf.reshape(S, 3 * N, 6)
    V = Jt.transpose(-1, -2) @ Jt + Jf2.transpose(-1, -2) @ Jf2
    gl = (Jt.transpose(-1, -2) @ rt.unsqueeze(-1) + Jf2.transpose(-1, -2) @ rf.reshape(S, 3 * N, 1)).squeeze(-1)
    Jgn = Jg.permute(1, 0, 2, 3).reshape(N, 3 * S, 4)
    U = Jgn.transpose(-1, -2) @ Jgn
    gth = (Jgn.transpose(-1, -2) @ rf.permute(1, 0, 2).reshape(N, 3 * S, 1)).squeeze(-1)
    W = (Jg.reshape(S * N, 3, 4).transpose(-1, -2) @ Jf.reshape(S * N, 3, 6)).reshape(S, 4 * N, 6)
    return V, gl, U, gth, W


def tare_blocks(m: JointModel, Jt: torch.Tensor, rt: torch.Tensor, b: torch.Tensor):
    """The tare offsets' blocks: ``∂r_τ,t/∂b_g = I/σ_τ`` on group ``g``'s frames, so ``U_b =
    diag_g((m_g/σ_τ² + 1/σ_b,g²) I₄) (4G, 4G)`` (``m_g`` contact frames in the group, the prior's
    ``1/σ_b²``), ``g_b = Σ_t∈g r_τ,t/σ_τ + b_g/σ_b,g² (4G,)`` and ``W_b (S, 4G, 6)`` = ``Jt/σ_τ``
    in the frame's group's rows."""
    t, S = m.tare, Jt.shape[0]
    eye4 = torch.eye(4, dtype=torch.float64)
    m_g = t.onehot.sum(0)  # contact frames per group
    Ub = torch.block_diag(*[(m_g[g] / m.st ** 2 + 1.0 / t.sb[g] ** 2) * eye4 for g in range(t.G)])
    gb = (t.onehot.T @ rt / m.st + b / t.sb[:, None] ** 2).reshape(-1)
    Wb = (t.onehot[:, :, None, None] * (Jt / m.st)[:, None]).reshape(S, 4 * t.G, 6)
    return Ub, gb, Wb


def linearise(m: JointModel, s: State, r: Residuals):
    """Gauss–Newton blocks of the whole cost at ``s``: ``V (S, 6, 6)``, ``g_l (S, 6)``, ``U (K,
    K)``, ``g_θ (K,)``, ``W (S, K, 6)`` (``K = 4N + 4G`` globals: per taxel ``(ω_i, log s_i)``,
    then the tare offsets): the data terms (:func:`gauss_newton_blocks`), the point prior
    (``I/σ_p²`` on each point, gradient ``(p − p₀)/σ_p²``) and the tare offsets (:func:`tare_blocks`)."""
    Jt = torque_rows(m, r.C, s.f)
    Jf, Jg = parallel_rows(m, s.f, r.u) if m.parallel else cop_rows(m, s.ls, s.f, s.p, r.rf, r.u, r.wbn)
    V, gl, U, gth, W = gauss_newton_blocks(Jt, Jf, Jg, r.rt, r.rf)
    V[:, 3:, 3:] += torch.eye(3, dtype=torch.float64) / m.sp ** 2  # the point prior
    gl[:, 3:] += (s.p - m.p0) / m.sp ** 2
    U, gth = torch.block_diag(*U), gth.reshape(-1)
    if m.tare.G:
        Ub, gb, Wb = tare_blocks(m, Jt, r.rt, s.b)
        U, gth, W = torch.block_diag(U, Ub), torch.cat([gth, gb]), torch.cat([W, Wb], 1)
    return V, gl, U, gth, W


def apply_step(s: State, dglob: torch.Tensor, dx: torch.Tensor) -> State:
    """``s`` moved by the globals' step ``δθ (K,)`` and the locals' ``δx (S, 6)``: rotations on
    the left, ``R_i ← exp([δω_i]×) R_i``; ``log s_i``, forces, points and offsets additively."""
    N, G = s.R.shape[0], s.b.shape[0]
    dth = dglob[:4 * N].reshape(N, 4)
    return State(roma.rotvec_to_rotmat(dth[:, :3]) @ s.R, s.ls + dth[:, 3], s.f + dx[:, :3], s.p + dx[:, 3:],
                  s.b + dglob[4 * N:].reshape(G, 4))
