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

Code: the model (fixed data, unknowns, residuals, cost, Gauss–Newton blocks) is
:mod:`.joint_model`, the Schur-complement step :mod:`.schur`; this module holds the options, the
result, the start, the Levenberg–Marquardt loop and the uncertainty, and :func:`refine_joint`
drives them.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
import torch

from copskin.tactile.cop import DEFAULT_SIGMA_PER_PITCH
from copskin.tactile.surface import DELTA_PER_PITCH

from . import joint_model as jm
from .problem import FitProblem
from .schur import block_pinv, reduced_system, schur_step

__all__ = ["JointConfig", "JointResult", "refine_joint", "GAINS", "MODELS"]

GAINS = ("none", "global", "taxel")
#: the readings' model: ``"cop"`` — the CoP mapping's spread ``M_i(p) f``; ``"parallel"`` —
#: every taxel reads a scaled copy of the contact force, ``R_i a_i = κ_i F`` with unknown
#: ``κ_i`` (an elastic layer whose kernel keeps the load's direction): only the part of each
#: rotated reading across the force direction is a residual
MODELS = ("cop", "parallel")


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
    directions that carried no information at the solution (:func:`.schur.block_pinv`)."""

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


def _noise_levels(problem: FitProblem, cfg: JointConfig):
    """``(σ_τ, σ_f)``: the config's, else the idle frames' torque RMS and reading std."""
    st = cfg.tau_noise or problem.counts.get("idle_tau_rms")
    sf = cfg.taxel_noise or problem.counts.get("idle_taxel_std")
    if not st or not sf:
        raise ValueError("refine_joint: the torque and taxel noise levels are unknown (no idle frames in the "
                         "recording); give JointConfig tau_noise and taxel_noise")
    return st, sf


def _tare_groups(problem: FitProblem, cfg: JointConfig, st: float) -> jm.Tare:
    """The tare groups to correct (module docstring): none when ``cfg.tare`` is off, the
    recording gave its own tare, or there are more than ``max_tare_groups``."""
    if not cfg.tare:
        return jm.Tare(note="off")
    if problem.tare_group is None or problem.tare_frames is None:
        return jm.Tare(note="the recording gave its own tau_tare")
    if len(problem.tare_frames) > int(cfg.max_tare_groups):
        return jm.Tare(note=(f"not corrected: {len(problem.tare_frames)} tare groups (calibration poses) > "
                             f"max_tare_groups {cfg.max_tare_groups}"))
    S, G = problem.num_samples, len(problem.tare_frames)
    grp = torch.from_numpy(np.asarray(problem.tare_group, dtype=np.int64))
    sb = float(st) / torch.sqrt(torch.from_numpy(np.asarray(problem.tare_frames, dtype=np.float64)))  # (G,)
    onehot = torch.zeros(S, G, dtype=torch.float64)
    onehot[torch.arange(S), grp] = 1.0
    return jm.Tare(G, "", grp, sb, onehot)


def _joint_model(problem: FitProblem, cfg: JointConfig, st: float, sf: float) -> jm.JointModel:
    """The fixed data of the cost from ``problem`` (points start at ``problem.points``)."""
    arr = problem.array
    pos, nrm = arr.geometry(torch.float64)
    p0 = problem.points.clone()
    C0, D = jm.torque_basis(problem, p0)
    return jm.JointModel(a=problem.forces_t, tau=problem.tau, p0=p0, C0=C0, D=D, pos=pos, nrm=nrm,
                       sigma=torch.full((problem.num_samples,), cfg.sigma_per_pitch * arr.pitch, dtype=torch.float64),
                       delta=DELTA_PER_PITCH * arr.pitch, st=st, sf=sf, sp=float(cfg.point_prior_pitch) * arr.pitch,
                       parallel=cfg.model == "parallel", tare=_tare_groups(problem, cfg, st))


def _start_forces(m: jm.JointModel, R: torch.Tensor, forces: torch.Tensor | None):
    """``(forces, f)``: the given start, else the torques' least squares ``f_t = C₀,t⁺ τ_t``
    (``(S, 3)``, N, sensor frame), and ``f`` its copy in which a *blind* frame (``‖f_t‖ < 1e-9``:
    its torque map vanishes) starts at its rotated readings' sum ``Σ_i R_i a_ti`` instead — at
    ``f = 0`` the parallel model's direction ``d = f/‖f‖`` is undefined and its Jacobian zero,
    so such a frame would never move and its readings would stay residuals."""
    if forces is None:
        # gelsd (SVD): the default CPU driver gelsy's last bits vary from run to run
        driver = "gelsd" if m.C0.device.type == "cpu" else None
        forces = torch.linalg.lstsq(m.C0, m.tau.unsqueeze(-1), driver=driver).solution.squeeze(-1)
    f = forces.detach().clone()
    blind = f.norm(dim=-1) < 1e-9
    if bool(blind.any()):
        f[blind] = torch.einsum("nij,snj->si", R, m.a[blind])
    return forces, f


def _start(m: jm.JointModel, rotations: torch.Tensor, gain: float, cfg: JointConfig, forces):
    """``(start state, start forces)``: the given rotations, every ``log s_i = log gain`` (0 for
    ``gains="none"`` or a non-positive gain), forces by :func:`_start_forces`, points at ``p0``,
    tare offsets 0."""
    N = m.a.shape[1]
    R = rotations.detach().clone().to(torch.float64)
    ls = torch.full((N,), math.log(gain) if gain > 0 else 0.0, dtype=torch.float64)
    if cfg.gains == "none":
        ls.zero_()
    forces, f = _start_forces(m, R, forces)
    return jm.State(R, ls, f, m.p0.clone(), torch.zeros(m.tare.G, 4, dtype=torch.float64)), forces


def _parameter_map(m: jm.JointModel, gains: str) -> torch.Tensor:
    """``E (K, P)``, ``K = 4N + 4G``: the free globals ``φ`` → per taxel ``(ω_i, log s_i)``
    (:func:`_gain_map`; the parallel model has no gain: ``κ`` absorbs any), then the tare
    offsets (all free)."""
    E = _gain_map(m.a.shape[1], "none" if m.parallel else gains)
    if m.tare.G:
        E = torch.block_diag(E, torch.eye(4 * m.tare.G, dtype=torch.float64))
    return E


def _levenberg_marquardt(m: jm.JointModel, E: torch.Tensor, s: jm.State, cfg: JointConfig, progress=None):
    """Minimise ``Φ`` from ``s``: per iteration linearise once, then try damped steps
    (:func:`.schur.schur_step`), ``μ ← 4μ`` until the cost falls (at most 12 tries; none: stop);
    an accepted step sets ``μ ← max(μ/3, 1e-9)``; stop after ``cfg.iterations`` or when the
    relative decrease is below ``cfg.tol``. Returns ``(state, residuals, cost per accepted
    iteration, iterations begun)``."""
    r = jm.residuals(m, s)
    cost = [jm.cost(m, r, s)]
    mu = float(cfg.damping)
    its = 0
    for its in range(1, int(cfg.iterations) + 1):
        V, gl, U, gth, W = jm.linearise(m, s, r)
        accepted = False
        for _ in range(12):
            dglob, dx = schur_step(V, gl, U, gth, W, E, mu)
            s_new = jm.apply_step(s, dglob, dx)
            r_new = jm.residuals(m, s_new)
            c_new = jm.cost(m, r_new, s_new)
            if math.isfinite(c_new) and c_new < cost[-1]:
                accepted = True
                break
            mu *= 4.0
        if not accepted:
            break
        rel = (cost[-1] - c_new) / max(cost[-1], 1e-300)
        s, r = s_new, r_new
        cost.append(c_new)
        mu = max(mu / 3.0, 1e-9)
        if progress is not None:
            progress(its, c_new)
        if rel < cfg.tol:
            break
    return s, r, cost, its


def _reduced_chi2(m: jm.JointModel, r: jm.Residuals, cost: float, E: torch.Tensor) -> float:
    """``χ²/dof = 2 Φ / (rows − unknowns)``: rows are the torque components, the reading
    components (2 per taxel in the parallel model: the part across the force), and the prior
    rows (3 per point, 4 per offset); unknowns 6 per frame and the free globals."""
    S = m.a.shape[0]
    n_f = r.rf.numel() * 2 // 3 if m.parallel else r.rf.numel()
    dof = max(r.rt.numel() + n_f + 3 * S + 4 * m.tare.G - 6 * S - E.shape[1], 1)  # prior rows count as data
    return 2.0 * cost / dof


def _rotation_std(m: jm.JointModel, E: torch.Tensor, s: jm.State, r: jm.Residuals, chi2: float):
    """``(angle_std_deg (N,), dropped directions)``: the covariance of the free globals
    ``χ² (Eᵀ A E)⁺`` from the undamped reduced matrix ``A`` (:func:`.schur.reduced_system`, all
    couplings kept); per taxel the largest eigenvalue of its rotation's 3×3 block, as a
    standard deviation in degrees (the worst axis)."""
    N = m.a.shape[1]
    V, _, U, _, W = jm.linearise(m, s, r)
    Vinv, dropped = block_pinv(V)
    A, _ = reduced_system(U, W, Vinv)
    cov = torch.linalg.pinv(E.T @ A @ E, hermitian=True) * chi2
    rot_idx = torch.arange(3 * N).reshape(N, 3)
    blocks = torch.stack([cov[idx][:, idx] for idx in rot_idx])
    return np.degrees(np.sqrt(np.clip(torch.linalg.eigvalsh(blocks)[:, -1].numpy(), 0.0, None))), dropped


def _refit_with_bounded_tare(problem: FitProblem, rotations, gain, cfg: JointConfig, forces, progress,
                             m: jm.JointModel, b: torch.Tensor) -> JointResult:
    """The data want a tare error its idle frames say is improbable (``|b_g| > tare_bound σ_b,g``
    in some component): model error (a response the readings' model does not hold) finds an
    outlet there. Clip ``b`` to ``± tare_bound σ_b``, subtract it from the tared torques, and
    refit everything else with the offsets fixed (same start and noise levels)."""
    t = m.tare
    ratio = float((b / t.sb[:, None]).abs().max())
    bound = float(cfg.tare_bound) * t.sb[:, None]
    b_fix = torch.maximum(torch.minimum(b, bound), -bound)
    shifted = FitProblem(**{**problem.__dict__, "tau": problem.tau - b_fix[t.grp]})
    out = refine_joint(shifted, rotations, gain, JointConfig(**{**cfg.to_dict(), "tare": False,
                                                                "tau_noise": float(m.st), "taxel_noise": float(m.sf)}),
                       forces=forces, progress=progress)
    out.tare_offset = b_fix.numpy()
    out.tare_note = (f"bounded: the estimate reached {ratio:.1f}x its prior std (sigma_tau/sqrt(n_g)); clipped "
                     f"to {cfg.tare_bound:g}x and the rest refitted with it fixed")
    return out


def refine_joint(problem: FitProblem, rotations: torch.Tensor, gain: float = 1.0,
                 config: JointConfig | None = None, forces: torch.Tensor | None = None,
                 progress=None) -> JointResult:
    """Maximum-likelihood refinement from ``rotations (N, 3, 3)`` and a global ``gain`` (see the
    module docstring). ``forces (S, 3)``: the start of the per-frame forces (default: least
    squares of the torques, ``f = C⁺ τ``); points start at ``problem.points``. ``progress``: an
    optional callable ``(iteration, cost)`` per accepted step."""
    cfg = config or JointConfig()
    cfg.validate()
    st, sf = _noise_levels(problem, cfg)
    m = _joint_model(problem, cfg, st, sf)
    start, forces = _start(m, rotations, gain, cfg, forces)
    E = _parameter_map(m, cfg.gains)
    s, r, cost, its = _levenberg_marquardt(m, E, start, cfg, progress)
    if m.tare.G and float((s.b / m.tare.sb[:, None]).abs().max()) > float(cfg.tare_bound):
        return _refit_with_bounded_tare(problem, rotations, gain, cfg, forces, progress, m, s.b)
    chi2 = _reduced_chi2(m, r, cost[-1], E)
    std, dropped = _rotation_std(m, E, s, r, chi2) if its else (np.full(m.a.shape[1], np.nan), 0)
    return JointResult(rotations=s.R, gains=s.ls.exp(), forces=s.f, points=s.p, cost=cost, tau_noise=float(st),
                       taxel_noise=float(sf), rms_tau=float(torch.sqrt((r.rt * r.rt).mean())) * float(st),
                       rms_taxel=float(torch.sqrt((r.rf * r.rf).mean())) * float(sf), chi2=chi2,
                       angle_std_deg=std, iterations=its, tare_offset=s.b.numpy() if m.tare.G else None,
                       tare_note=m.tare.note, dropped_directions=dropped)
