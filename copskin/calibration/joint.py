"""Joint (errors-in-variables) refinement of the orientation fit: taxel rotations, reading
gains, and every frame's contact force and point, by maximum likelihood.

The paper's fit (:mod:`.orientation`) treats the CoP force computed from the readings as exact
and the torques as noisy. Both are measurements. Model of contact frame ``t`` (``S`` frames)
and taxel ``i`` (``N`` taxels), everything in the sensor frame ``S`` unless named:

* torques (tared, N·m): ``τ_t = C(p_t) f_t + e_τ``, ``e_τ ~ N(0, σ_τ² I₄)``, with
  ``C(p) = −J_B(p)ᵀ R_BS`` — affine in ``p`` for a point fixed to the module's link
  (``J(p) = J_v(o) − [p − o]× J_ω``), so ``C(p) = C₀ + Σ_k (p − p₀)_k D_k`` is exact from four
  MuJoCo Jacobians per frame;
* readings (raw, taxel frames, N): ``R_i a_ti = M_i(p_t) f_t / s_i + e_ti``,
  ``e_ti ~ N(0, σ_f² I₃)`` (the gain divides the model, so the noise on the raw readings keeps
  its level), with ``M_i(p) f = w_i (b_i (n·f) + f − n (n·f))`` the CoP mapping's spread
  (:func:`copskin.tactile.cop.cop_to_taxels`, σ fixed) and ``s_i`` the readings' correction
  gains (``s_i R_i a ≈ M f``): ``"none"`` (all 1), ``"global"`` (one ``s``), ``"taxel"`` (one
  per taxel: the free similarity ``Q_i = s_i R_i``).

Unknowns: ``R_i ∈ SO(3)`` and ``log s_i`` (global, per taxel), ``f_t ∈ R³`` and ``p_t ∈ R³``
(local, per frame; the point is free in 3D: the simulator's contact point sits below the taxel
surface by the pads' penetration). Cost
``Φ = ½ Σ_t ‖(C(p_t) f_t − τ_t)/σ_τ‖² + ½ Σ_t,i ‖(R_i a_ti − M_i(p_t) f_t / s_i)/σ_f‖²``
(all taxels: the noise model holds for unloaded taxels too) plus a weak Gaussian prior on each
point about its start, ``½ Σ_t ‖(p_t − p_t⁰)/σ_p‖²`` with ``σ_p`` one pitch (it changes nothing
where the data pin the point — ≈ 0.1 mm — but stops weak contacts from explaining their readings
as "no contact" with the point metres away and a long lever), minimised by Levenberg–Marquardt
with the Schur complement on the local blocks (as in bundle adjustment): per frame a 6×6 block
``V_t``, globally a ``(3N + g) × (3N + g)`` reduced system; rotations update on the left,
``R_i ← exp([δω_i]×) R_i`` (``∂(R_i a)/∂ω_i = −[R_i a]×``), gains as ``log s_i``. ``∂M_i f/∂p`` by central
differences (step ``1e-6`` m).

**Tare correction** (``tare``, default on): each frame's tare is the mean torque of ``n_g`` idle
frames (:func:`.problem.tare_torques`), so its error ``~ N(0, σ_τ²/n_g)`` is *common* to every
frame tared with the same idle frames (group ``g``: at one calibration pose, all of them). It
acts on all frames like a constant torque, which the fit would otherwise absorb into a common
rotation of the taxels (at 240 idle frames and 2 mN·m, 0.13 mN·m per joint: ≈ 0.1–0.4° on the
index tip). The model is ``τ_t = C(p_t) f_t + b_g(t) + e_τ`` with a free offset ``b_g ∈ R⁴``
per group under its prior ``½ Σ_g ‖b_g‖² n_g/σ_τ²`` (``n_g`` idle frames per tare; ``b_g`` is
the tare's error with the opposite sign: the tared torques carry ``+b_g``) — the
maximum-likelihood use of the idle frames, which the contact frames then sharpen (their force magnitudes vary, a rotation's torque
scales with them, an offset does not). Up to ``max_tare_groups`` groups (pose clusters of the
idle frames, :func:`.problem.tare_torques`); with more the correction is skipped and said so.
The torque check (:mod:`.orientation`) still compares with the tared torques as recorded.

Noise levels: ``σ_τ`` the idle frames' torque RMS about their tare, ``σ_f`` the idle frames'
reading std (both measured from the recording, :func:`.problem.prepare`), unless given.
Uncertainty: the rotation block of ``A⁻¹`` (reduced Gauss–Newton matrix, all couplings kept)
scaled by the reduced χ², worst axis → ``angle_std_deg``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
import roma
import torch

from copskin.tactile.cop import DEFAULT_SIGMA_PER_PITCH
from copskin.tactile.spread import apply_m, spread_model
from copskin.tactile.surface import DELTA_PER_PITCH

from .problem import FitProblem

__all__ = ["JointConfig", "JointResult", "refine_joint", "GAINS", "MODELS"]

GAINS = ("none", "global", "taxel")
#: the readings' model: ``"cop"`` — the CoP mapping's spread ``M_i(p) f``; ``"parallel"`` —
#: every taxel reads a scaled copy of the contact force, ``R_i a_i = κ_i F`` with unknown
#: ``κ_i`` (an elastic layer whose kernel keeps the load's direction): only the part of each
#: rotated reading across the force direction is a residual
MODELS = ("cop", "parallel")
_FD = 1e-6  # m, central-difference step of ∂M f/∂p


@dataclass
class JointConfig:
    """Options of :func:`refine_joint`: ``iterations`` (LM steps, at most), ``gains`` (see the
    module docstring), ``tau_noise``/``taxel_noise`` (N·m, N; ``None``: measured from the idle
    frames), ``sigma_per_pitch`` (the mapping's spread), ``damping`` (LM start), ``tol``
    (stop when the relative cost decrease of an accepted step is below it),
    ``point_prior_pitch`` (std of the points' Gaussian prior about their start, in pitches),
    ``tare`` (estimate the tare correction, up to ``max_tare_groups`` groups), ``tare_bound``
    (the correction may not exceed this many prior standard deviations ``σ_τ/√n_g`` per
    component; an estimate beyond is clipped to it and the rest refitted with the offsets
    fixed, and said so: issue 16 saw estimates 8–14× the prior that tripled the error)."""

    iterations: int = 30
    gains: str = "global"
    tau_noise: float | None = None
    taxel_noise: float | None = None
    sigma_per_pitch: float = DEFAULT_SIGMA_PER_PITCH
    damping: float = 1e-3
    tol: float = 1e-7
    point_prior_pitch: float = 1.0
    model: str = "cop"
    tare: bool = True
    max_tare_groups: int = 16
    tare_bound: float = 3.0

    def validate(self) -> None:
        if int(self.iterations) < 0:
            raise ValueError(f"JointConfig iterations: expected >= 0, got {self.iterations}")
        if self.gains not in GAINS:
            raise ValueError(f"JointConfig gains: expected one of {GAINS}, got {self.gains!r}")
        for name in ("tau_noise", "taxel_noise"):
            v = getattr(self, name)
            if v is not None and not (v > 0 and math.isfinite(v)):
                raise ValueError(f"JointConfig {name}: expected a positive noise level or None, got {v}")
        if self.model not in MODELS:
            raise ValueError(f"JointConfig model: expected one of {MODELS}, got {self.model!r}")
        if not self.point_prior_pitch > 0:
            raise ValueError(f"JointConfig point_prior_pitch: expected > 0, got {self.point_prior_pitch}")
        if not self.sigma_per_pitch > 0:
            raise ValueError(f"JointConfig sigma_per_pitch: expected > 0, got {self.sigma_per_pitch}")
        if not self.tare_bound > 0:
            raise ValueError(f"JointConfig tare_bound: expected > 0 prior standard deviations, got {self.tare_bound}")
        if int(self.max_tare_groups) < 1:
            raise ValueError(f"JointConfig max_tare_groups: expected >= 1, got {self.max_tare_groups}")

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class JointResult:
    """``rotations (N, 3, 3)``, ``gains (N,)`` (correction gains ``s_i`` that multiply the
    readings, ``s_i R_i a ≈ M f``: ``1/s_i`` is the taxel's sensitivity relative to the
    mapping), per-frame ``forces``
    and ``points`` ``(S, 3)``, the cost per accepted iteration, the noise levels used, the RMS
    torque and reading residuals of the joint model, the reduced χ², ``angle_std_deg (N,)`` and
    the tare correction ``tare_offset (G, 4)`` (N·m, added to the tared torques' model; ``None``
    when not estimated) with ``tare_note`` saying why not; ``dropped_directions``: per-frame
    directions that carried no information at the solution (:func:`_block_pinv`)."""

    rotations: torch.Tensor
    gains: torch.Tensor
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
    dropped_directions: int = 0


def _torque_basis(problem: FitProblem, p0: torch.Tensor):
    """``C₀ (S, 4, 3)`` at ``p0`` and ``D (S, 3, 4, 3)``: ``C(p) = C₀ + Σ_k (p − p₀)_k D_k``."""
    kin, q = problem.kinematics, problem.q
    if kin is None or q is None:
        raise ValueError("refine_joint problem: needs the hand kinematics and joint angles (use prepare())")
    h = 0.01
    p = p0.detach().numpy()
    C0 = kin.torque_maps(q, p)
    D = np.stack([(kin.torque_maps(q, p + h * np.eye(3)[k]) - C0) / h for k in range(3)], 1)
    return torch.from_numpy(C0), torch.from_numpy(D)


def _block_pinv(V: torch.Tensor, rtol: float = 1e-10) -> tuple[torch.Tensor, int]:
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


def _skew(u: torch.Tensor) -> torch.Tensor:
    """``[u]× (..., 3, 3)``."""
    z = torch.zeros_like(u[..., 0])
    return torch.stack([torch.stack([z, -u[..., 2], u[..., 1]], -1),
                        torch.stack([u[..., 2], z, -u[..., 0]], -1),
                        torch.stack([-u[..., 1], u[..., 0], z], -1)], -2)


def _gain_map(N: int, gains: str) -> torch.Tensor:
    """``E (4N, P)``: the free parameters ``φ`` → per-taxel ``θ_i = (ω_i, log s_i)``."""
    cols = 3 * N + {"none": 0, "global": 1, "taxel": N}[gains]
    E = torch.zeros(4 * N, cols, dtype=torch.float64)
    for i in range(N):
        for k in range(3):
            E[4 * i + k, 3 * i + k] = 1.0
        if gains == "global":
            E[4 * i + 3, 3 * N] = 1.0
        elif gains == "taxel":
            E[4 * i + 3, 3 * N + i] = 1.0
    return E


def refine_joint(problem: FitProblem, rotations: torch.Tensor, gain: float = 1.0,
                 config: JointConfig | None = None, forces: torch.Tensor | None = None,
                 progress=None) -> JointResult:
    """Maximum-likelihood refinement from ``rotations (N, 3, 3)`` and a global ``gain`` (see the
    module docstring). ``forces (S, 3)``: the start of the per-frame forces (default: least
    squares of the torques, ``f = C⁺ τ``); points start at ``problem.points``."""
    cfg = config or JointConfig()
    cfg.validate()
    arr = problem.array
    pos, nrm = arr.geometry(torch.float64)
    S, N = problem.num_samples, arr.num_taxels
    sigma = torch.full((S,), cfg.sigma_per_pitch * arr.pitch, dtype=torch.float64)
    delta = DELTA_PER_PITCH * arr.pitch
    st = cfg.tau_noise or problem.counts.get("idle_tau_rms")
    sf = cfg.taxel_noise or problem.counts.get("idle_taxel_std")
    if not st or not sf:
        raise ValueError("refine_joint: the torque and taxel noise levels are unknown (no idle frames in the "
                         "recording); give JointConfig tau_noise and taxel_noise")
    a = problem.forces_t
    tau = problem.tau
    p0 = problem.points.clone()
    C0, D = _torque_basis(problem, p0)
    parallel = cfg.model == "parallel"
    E = _gain_map(N, "none" if parallel else cfg.gains)  # κ absorbs any reading gain
    eye3 = torch.eye(3, dtype=torch.float64)

    R = rotations.detach().clone().to(torch.float64)
    ls = torch.full((N,), math.log(gain) if gain > 0 else 0.0, dtype=torch.float64)
    if cfg.gains == "none":
        ls.zero_()
    p = p0.clone()
    if forces is None:  # f = C⁺ τ at the start points
        forces = torch.linalg.lstsq(C0, tau.unsqueeze(-1)).solution.squeeze(-1)
    f = forces.detach().clone()
    # a frame whose torques give no force (a blind frame: its torque map vanishes) starts at the
    # readings' sum: at f = 0 the parallel model's direction d = f/‖f‖ is undefined and its
    # Jacobian zero, so such a frame would never move and its readings would stay residuals
    blind = f.norm(dim=-1) < 1e-9
    if bool(blind.any()):
        f[blind] = torch.einsum("nij,snj->si", R, a[blind])

    G, tare_note = 0, ""
    if not cfg.tare:
        tare_note = "off"
    elif problem.tare_group is None or problem.tare_frames is None:
        tare_note = "the recording gave its own tau_tare"
    elif len(problem.tare_frames) > int(cfg.max_tare_groups):
        tare_note = (f"not corrected: {len(problem.tare_frames)} tare groups (calibration poses) > "
                     f"max_tare_groups {cfg.max_tare_groups}")
    else:
        G = len(problem.tare_frames)
        grp = torch.from_numpy(np.asarray(problem.tare_group, dtype=np.int64))
        sb = float(st) / torch.sqrt(torch.from_numpy(np.asarray(problem.tare_frames, dtype=np.float64)))  # (G,)
        onehot = torch.zeros(S, G, dtype=torch.float64)
        onehot[torch.arange(S), grp] = 1.0
    b = torch.zeros(G, 4, dtype=torch.float64)

    def residuals(R, ls, f, p, b):
        C = C0 + torch.einsum("sk,skij->sij", p - p0, D)
        rt = torch.einsum("sij,sj->si", C, f) - tau
        if G:
            rt = rt + b[grp]
        rt = rt / st
        u = torch.einsum("nij,snj->sni", R, a)
        if parallel:  # the component of each rotated reading across the force direction
            d = f / f.norm(dim=-1, keepdim=True).clamp_min(1e-12)
            rf = (u - (u * d.unsqueeze(1)).sum(-1, keepdim=True) * d.unsqueeze(1)) / sf
            return rt, rf, C, u, None
        w, bdir, n = spread_model(p, pos, nrm, sigma, delta)
        w = w * torch.exp(-ls)  # the gain divides the model, not the readings: the noise stays σ_f
        rf = (u - apply_m(w, bdir, n, f)) / sf
        return rt, rf, C, u, (w, bdir, n)

    sp = float(cfg.point_prior_pitch) * arr.pitch

    def cost_of(rt, rf, p, b):
        rp = (p - p0) / sp
        c = (rt * rt).sum() + (rf * rf).sum() + (rp * rp).sum()
        if G:
            c = c + ((b / sb[:, None]) ** 2).sum()
        return 0.5 * float(c)

    def cop_rows(ls, f, p, rf, u, wbn):
        """Taxel rows of the CoP model: local ``(S, N, 3, 6)``, global ``(S, N, 3, 4)``."""
        w, b, n = wbn
        nn = n[:, :, None] * n[:, None, :]
        M = w[..., None, None] * (b[..., :, None] * n[:, None, None, :] + eye3 - nn[:, None])
        dm = []
        for k in range(3):
            e = torch.zeros(3, dtype=torch.float64)
            e[k] = _FD
            dm.append((apply_m(*spread_model(p + e, pos, nrm, sigma, delta), f)
                       - apply_m(*spread_model(p - e, pos, nrm, sigma, delta), f)) / (2 * _FD))
        g = torch.exp(-ls)[None, :, None, None]  # wbn's w already carries it; the differences not
        Jf = -torch.cat([M, g * torch.stack(dm, -1)], -1) / sf
        Jg = torch.cat([-_skew(u), (u - sf * rf).unsqueeze(-1)], -1) / sf  # ∂r/∂ℓ = +M f / s
        return Jf, Jg

    def linearise(ls, f, p, b, rt, rf, C, u, wbn):
        """Gauss–Newton blocks: ``V (S, 6, 6)``, ``g_l (S, 6)``, ``U (K, K)``, ``g_θ (K,)``,
        ``W (S, K, 6)`` (``K = 4N + 4G`` globals: per taxel ``(ω_i, log s_i)``, then the tare
        offsets) from the local torque rows ``(S, 4, 6)``, local taxel rows ``(S, N, 3, 6)``
        and global taxel rows ``(S, N, 3, 4)``."""
        Jt = torch.cat([C, torch.einsum("skij,sj->sik", D, f)], -1) / st
        if parallel:
            fn = f.norm(dim=-1, keepdim=True).clamp_min(1e-12)
            d = f / fn
            P = eye3 - d[:, :, None] * d[:, None, :]  # (S, 3, 3)
            du = (u * d.unsqueeze(1)).sum(-1)  # (S, N)
            uP = torch.einsum("sna,sab->snb", u, P)  # uᵀP
            dF = -(du[..., None, None] * P.unsqueeze(1) + d[:, None, :, None] * uP.unsqueeze(-2)) / fn[:, :, None, None]
            Jf = torch.cat([dF, torch.zeros(S, N, 3, 3, dtype=torch.float64)], -1) / sf
            Jg = torch.cat([-torch.einsum("sab,snbc->snac", P, _skew(u)),
                            torch.zeros(S, N, 3, 1, dtype=torch.float64)], -1) / sf
        else:
            Jf, Jg = cop_rows(ls, f, p, rf, u, wbn)
        Jf2 = Jf.reshape(S, 3 * N, 6)
        V = Jt.transpose(-1, -2) @ Jt + Jf2.transpose(-1, -2) @ Jf2
        gl = (Jt.transpose(-1, -2) @ rt.unsqueeze(-1) + Jf2.transpose(-1, -2) @ rf.reshape(S, 3 * N, 1)).squeeze(-1)
        Jgn = Jg.permute(1, 0, 2, 3).reshape(N, 3 * S, 4)
        U = Jgn.transpose(-1, -2) @ Jgn
        gth = (Jgn.transpose(-1, -2) @ rf.permute(1, 0, 2).reshape(N, 3 * S, 1)).squeeze(-1)
        W = (Jg.reshape(S * N, 3, 4).transpose(-1, -2) @ Jf.reshape(S * N, 3, 6)).reshape(S, 4 * N, 6)
        V[:, 3:, 3:] += torch.eye(3, dtype=torch.float64) / sp ** 2  # the point prior
        gl[:, 3:] += (p - p0) / sp ** 2
        U, gth = torch.block_diag(*U), gth.reshape(-1)
        if G:  # tare offsets: ∂r_τ/∂b_g = I/σ_τ on the group's frames
            m_g = onehot.sum(0)  # contact frames per group
            Ub = torch.block_diag(*[(m_g[g] / st ** 2 + 1.0 / sb[g] ** 2) * eye4 for g in range(G)])
            gb = (onehot.T @ rt / st + b / sb[:, None] ** 2).reshape(-1)
            Wb = (onehot[:, :, None, None] * (Jt / st)[:, None]).reshape(S, 4 * G, 6)
            U, gth, W = torch.block_diag(U, Ub), torch.cat([gth, gb]), torch.cat([W, Wb], 1)
        return V, gl, U, gth, W

    eye4 = torch.eye(4, dtype=torch.float64)
    if G:
        E = torch.block_diag(E, torch.eye(4 * G, dtype=torch.float64))
    K = E.shape[0]
    rt, rf, C, u, wbn = residuals(R, ls, f, p, b)
    cost = [cost_of(rt, rf, p, b)]
    mu = float(cfg.damping)
    its = 0
    A = None
    for its in range(1, int(cfg.iterations) + 1):
        V, gl, U, gth, W = linearise(ls, f, p, b, rt, rf, C, u, wbn)
        accepted = False
        for _ in range(12):
            Vd = V + mu * torch.diag_embed(torch.diagonal(V, dim1=-2, dim2=-1))
            Vinv, _ = _block_pinv(Vd)
            WV = W @ Vinv  # (S, K, 6)
            Ud = U + mu * torch.diag(torch.diagonal(U))
            WV2 = WV.permute(1, 0, 2).reshape(K, S * 6)
            A = Ud - WV2 @ W.permute(1, 0, 2).reshape(K, S * 6).T
            bvec = gth - WV2 @ gl.reshape(-1)
            Ap = E.T @ A @ E
            Ap = Ap + 1e-12 * torch.eye(Ap.shape[0], dtype=torch.float64) * float(torch.diagonal(Ap).mean())
            dphi = -torch.linalg.solve(Ap, E.T @ bvec)
            dglob = E @ dphi
            dth = dglob[:4 * N].reshape(N, 4)
            dx = -(Vinv @ (gl.unsqueeze(-1) + W.transpose(-1, -2) @ dglob.view(1, -1, 1))).squeeze(-1)
            R_new = roma.rotvec_to_rotmat(dth[:, :3]) @ R
            ls_new = ls + dth[:, 3]
            b_new = b + dglob[4 * N:].reshape(G, 4)
            f_new, p_new = f + dx[:, :3], p + dx[:, 3:]
            rt_n, rf_n, C_n, u_n, wbn_n = residuals(R_new, ls_new, f_new, p_new, b_new)
            c_new = cost_of(rt_n, rf_n, p_new, b_new)
            if math.isfinite(c_new) and c_new < cost[-1]:
                accepted = True
                break
            mu *= 4.0
        if not accepted:
            break
        rel = (cost[-1] - c_new) / max(cost[-1], 1e-300)
        R, ls, f, p, b = R_new, ls_new, f_new, p_new, b_new
        rt, rf, C, u, wbn = rt_n, rf_n, C_n, u_n, wbn_n
        cost.append(c_new)
        mu = max(mu / 3.0, 1e-9)
        if progress is not None:
            progress(its, c_new)
        if rel < cfg.tol:
            break
    # uncertainty at the solution: undamped reduced Gauss–Newton matrix
    n_f = rf.numel() * 2 // 3 if parallel else rf.numel()  # across-force part: 2 per taxel
    dof = max(rt.numel() + n_f + 3 * S + 4 * G - 6 * S - E.shape[1], 1)  # prior rows count as data
    chi2 = 2.0 * cost[-1] / dof
    std = np.full(N, np.nan)
    dropped = 0
    if A is not None:
        V, _, U, _, W = linearise(ls, f, p, b, rt, rf, C, u, wbn)
        Vinv, dropped = _block_pinv(V)
        A = U - (W @ Vinv).permute(1, 0, 2).reshape(K, S * 6) @ W.permute(1, 0, 2).reshape(K, S * 6).T
        Ap = E.T @ A @ E
        cov = torch.linalg.pinv(Ap, hermitian=True) * chi2
        rot_idx = torch.arange(3 * N).reshape(N, 3)
        blocks = torch.stack([cov[idx][:, idx] for idx in rot_idx])
        std = np.degrees(np.sqrt(np.clip(torch.linalg.eigvalsh(blocks)[:, -1].numpy(), 0.0, None)))
    if G and float((b / sb[:, None]).abs().max()) > float(cfg.tare_bound):
        # the data want a tare error its idle frames say is improbable: model error (a response
        # the readings' model does not hold) finds an outlet there. Bound it and refit the rest.
        ratio = float((b / sb[:, None]).abs().max())
        bound = float(cfg.tare_bound) * sb[:, None]
        b_fix = torch.maximum(torch.minimum(b, bound), -bound)
        shifted = FitProblem(**{**problem.__dict__, "tau": problem.tau - b_fix[grp]})
        out = refine_joint(shifted, rotations, gain, JointConfig(**{**cfg.to_dict(), "tare": False,
                                                                    "tau_noise": float(st), "taxel_noise": float(sf)}),
                           forces=forces, progress=progress)
        out.tare_offset = b_fix.numpy()
        out.tare_note = (f"bounded: the estimate reached {ratio:.1f}x its prior std (sigma_tau/sqrt(n_g)); clipped "
                         f"to {cfg.tare_bound:g}x and the rest refitted with it fixed")
        return out
    return JointResult(rotations=R, gains=ls.exp(), forces=f, points=p, cost=cost, tau_noise=float(st),
                       taxel_noise=float(sf), rms_tau=float(torch.sqrt((rt * rt).mean())) * float(st),
                       rms_taxel=float(torch.sqrt((rf * rf).mean())) * float(sf), chi2=chi2,
                       angle_std_deg=std, iterations=its, tare_offset=b.numpy() if G else None,
                       tare_note=tare_note, dropped_directions=dropped)
