"""Taxel orientations from joint torques: the R9+SVD fit (paper Sec. 3.3, App. A).

Model, per contact frame ``t`` (a :class:`~copskin.calibration.problem.FitProblem`):

* rotate the raw readings into the sensor frame with the current rotations,
  ``f_S,ti = R_i f_T,ti`` with ``R_i = SVD⁺(P_i)`` (:func:`copskin.tactile.rotations.svd_project`,
  roma's special Procrustes: finite gradients at the nominal start);
* the paper's CoP force at the fixed, rotation-invariant point ``p_t``:
  ``f_t = g (AᵀA + λ²I)⁻¹ Aᵀ b`` over the active taxels, ``A`` stacking ``M_i(p_t)`` (σ),
  ``g`` an optional global force gain (1 by default);
* predicted torques ``τ̂_t = C_t f_t`` with ``C_t = −J_Bᵀ R_BS`` (base frame, from MuJoCo);
* loss: ``mean_t,k (τ̂_tk − τ_tk)²`` against the tared torques. Adam (lr 0.1, 100 full-batch
  steps by default) on ``P`` (and, optionally, ``log σ``, ``λ`` and ``log g``).

Least-squares initialisation (``init="lstsq"``): ``f_t`` is linear in the rotated readings, so
``τ̂_t = Σ_i G_ti Q_i f_T,ti`` with ``G_ti = g C_t (AᵀA + λ²I)⁻¹ M_iᵀ`` is linear in free
matrices ``Q_i``; solve for all ``9N`` entries (ridge ``ridge · mean diag`` toward the nominal
rotations, which keeps unexcited taxels there) and project each ``Q_i`` onto SO(3).

Confidence (per taxel): for a small rotation ``ω`` of taxel ``i``, ``δτ_t = −G_ti [u_ti]× ω``
(``u = R_i f_T``), so the Gauss–Newton information is ``H_i = Σ_t (G_ti [u_ti]×)ᵀ(G_ti [u_ti]×)``
and ``σ_ω = σ_τ / sqrt(λ_min(H_i))`` is the worst-axis standard error of its rotation (rad)
given the residual torque noise ``σ_τ`` (per-taxel block only; couplings between taxels are
ignored). A taxel is *flagged* when ``σ_ω`` exceeds ``flag_deg`` or it is active in fewer
than ``min_samples`` frames: listed in the output, never dropped from the error reports.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import torch

from copskin.tactile.spread import normal_equations, spread_model
from copskin.tactile.rotations import geodesic_angle, svd_project
from copskin.tactile.surface import DELTA_PER_PITCH

from .fit_config import INITS, FitConfig
from .joint_stage import joint_stage
from .problem import FitProblem, predict_torques

__all__ = ["FitConfig", "FitResult", "fit_orientations", "predict_torques", "lstsq_rotations",
           "taxel_confidence", "orientation_errors_deg", "INITS"]

@dataclass
class FitResult:
    """Fitted rotations ``(N, 3, 3)`` (numpy), the start (``init_rotations``) and the nominal
    ones, the loss per step, torque RMS residuals (N·m) at the nominal rotations, at the start
    and after the fit, the mapping parameters and the per-taxel confidence. ``predictor``: the
    torque check's predictor (rotations ``(N, 3, 3)`` → ``τ̂ (S, 4)``, with the fit's points,
    gains and readings' model), ``tau``: the tared torques it is compared with; ``rms_at``
    evaluates it at other rotations (the true ones in simulation)."""

    rotations: np.ndarray
    init_rotations: np.ndarray
    nominal_rotations: np.ndarray
    loss: list
    rms_nominal: float
    rms_init: float
    rms_after: float
    sigma: float
    lam: float
    gain: float
    angle_std_deg: np.ndarray
    active_samples: np.ndarray
    flagged: list
    seconds: float
    config: FitConfig
    counts: dict = field(default_factory=dict)
    taxel_gains: np.ndarray | None = None
    joint: dict = field(default_factory=dict)
    adam_rotations: np.ndarray | None = None
    tau_hat_nominal: np.ndarray | None = None
    tau_hat: np.ndarray | None = None
    predictor: object = None
    tau: np.ndarray | None = None
    floor_factor: float = 1.0

    def rms_at(self, rotations) -> float:
        """Torque RMS (N·m) of the same check at ``rotations (N, 3, 3)``."""
        if self.predictor is None or self.tau is None:
            raise ValueError("FitResult.rms_at: this result carries no predictor")
        R = torch.as_tensor(np.asarray(rotations), dtype=torch.float64)
        if R.shape != (len(self.rotations), 3, 3):
            raise ValueError(f"rms_at rotations: expected shape ({len(self.rotations)}, 3, 3), got {tuple(R.shape)}")
        return float(np.sqrt(((np.asarray(self.predictor(R)) - self.tau) ** 2).mean()))

    @property
    def residual_drop(self) -> float:
        return self.rms_nominal / max(self.rms_after, 1e-300)

    @property
    def excess_drop(self) -> float | None:
        """Drop of the residual *above the torque noise floor* ``σ_τ`` (the idle frames' torque
        RMS, times ``floor_factor``: √(3/4) for a check that fits one magnitude per frame):
        ``sqrt(rms_nominal² − σ²) / sqrt(rms_after² − σ²)`` — the part of the residual the
        rotations can explain; ``inf`` when the fit reaches the floor, ``None`` without idle
        frames. The raw drop cannot exceed ``rms_nominal / σ`` (2× on a phalanx patch at 2 mN·m)."""
        s = self.counts.get("idle_tau_rms")
        if not s:
            return None
        s = s * self.floor_factor
        ex_after = self.rms_after ** 2 - s ** 2
        ex_nom = max(self.rms_nominal ** 2 - s ** 2, 0.0)
        return math.inf if ex_after <= 0 else math.sqrt(ex_nom / ex_after)

    def warnings(self) -> list[str]:
        """Reasons not to trust the fit: a residual well above the idle frames' torque noise (or,
        without idle noise, a drop below 3×) — the mapping does not explain the torques: wrong
        σ/gain, a sensor response unlike the spread model, untared torques — or most taxels
        flagged."""
        out = []
        noise = self.counts.get("idle_tau_rms")
        if noise:
            if self.rms_after > 1.5 * noise:
                out.append(f"the torque residual after the fit ({self.rms_after * 1e3:.2f} mN·m) is "
                           f"{self.rms_after / noise:.1f}x the torque noise of the idle frames ({noise * 1e3:.2f} "
                           f"mN·m): the CoP mapping does not explain the torques, so the rotations absorb model error")
        elif self.residual_drop < 3.0:
            out.append(f"the torque residual dropped only {self.residual_drop:.1f}x (nominal "
                       f"{self.rms_nominal * 1e3:.2f} -> {self.rms_after * 1e3:.2f} mN·m): the CoP mapping does not "
                       f"explain the torques well, so the rotations absorb model error")
        chi2 = self.joint.get("chi2")
        if chi2 is not None and chi2 > 1.5 and not self.joint.get("rejected"):
            out.append(f"the joint refinement's reduced chi-square is {chi2:.2f} (1 when the mapping explains "
                       f"readings and torques to their noise): the sensor's response is not the CoP mapping's")
        if str(self.joint.get("tare_note", "")).startswith(("not corrected", "bounded")):
            out.append(f"the tare's common error was {self.joint['tare_note']}")
        if self.joint.get("skipped"):
            out.append(f"the joint refinement was skipped: {self.joint['skipped']}")
        if self.joint.get("rejected"):
            out.append(f"the joint refinement was not used (the Adam rotations are returned): {self.joint['rejected']}")
        if len(self.flagged) > len(self.angle_std_deg) // 2:
            out.append(f"{len(self.flagged)} of {len(self.angle_std_deg)} taxels are flagged (predicted std > "
                       f"{self.config.flag_deg}° or < {self.config.min_samples} active frames)")
        return out


def _design(problem: FitProblem, sigma: float, lam: float, gain: float, mapping: str = "cop") -> torch.Tensor:
    """``G (S, N, 4, 3)``: torque per unit sensor-frame force of each taxel (linear model)."""
    a = problem.array
    if mapping == "sum":
        return gain * problem.active[:, :, None, None] * problem.torque_maps[:, None]
    pos, nrm = a.geometry(torch.float64)
    S = problem.num_samples
    w, b, n = spread_model(problem.points, pos, nrm, torch.full((S,), sigma, dtype=torch.float64),
                           DELTA_PER_PITCH * a.pitch)
    ata, _ = normal_equations(w, b, n, problem.active.double(), torch.zeros_like(problem.forces_t),
                               torch.full((S,), lam, dtype=torch.float64))
    eye = torch.eye(3, dtype=torch.float64)
    # M_iᵀ = w_i (n b_iᵀ + I − n nᵀ), masked to the active taxels
    mt = (w * problem.active).unsqueeze(-1).unsqueeze(-1) * (
        n[:, None, :, None] * b[:, :, None, :] + eye - (n[:, :, None] * n[:, None, :])[:, None])
    k = torch.linalg.solve(ata, torch.eye(3, dtype=torch.float64).expand(S, 3, 3))
    return gain * torch.einsum("tkj,tjl,tnlm->tnkm", problem.torque_maps, k, mt)


def _design_matrix(problem: FitProblem, sigma: float, lam: float, mapping: str = "cop") -> torch.Tensor:
    """``X (4S, 9N)`` with ``τ̂ = X vec(Q)`` for free per-taxel matrices ``Q (N, 3, 3)`` at gain 1:
    ``X[(t, k), (i, a, b)] = G_ti[k, a] f_T,ti[b]``."""
    G = _design(problem, sigma, lam, 1.0, mapping)
    S, N = G.shape[:2]
    return torch.einsum("tnka,tnb->tknab", G, problem.forces_t).reshape(S * 4, N * 9)


def lstsq_rotations(problem: FitProblem, nominal: torch.Tensor, sigma: float, lam: float, gain: float = 1.0,
                    ridge: float = 1e-3, mapping: str = "cop") -> torch.Tensor:
    """Least-squares start: free ``Q_i`` from the linear model, projected onto SO(3)."""
    X = gain * _design_matrix(problem, sigma, lam, mapping)
    N = problem.array.num_taxels
    y = problem.tau.reshape(-1)
    xtx = X.T @ X
    mu = ridge * float(torch.diagonal(xtx).mean()) + 1e-30
    q0 = nominal.reshape(-1)
    sol = torch.linalg.solve(xtx + mu * torch.eye(N * 9, dtype=X.dtype), X.T @ y + mu * q0)
    return svd_project(sol.reshape(N, 3, 3))


def taxel_confidence(problem: FitProblem, rotations: torch.Tensor, sigma: float, lam: float, gain: float,
                     noise: float, flag_deg: float, min_samples: int, mapping: str = "cop"):
    """``(angle_std_deg (N,), active_samples (N,), flagged list)`` (see the module docstring)."""
    G = _design(problem, sigma, lam, gain, mapping)
    u = torch.einsum("nij,tnj->tni", rotations, problem.forces_t)
    ux = torch.zeros(*u.shape, 3, dtype=u.dtype)
    ux[..., 0, 1], ux[..., 0, 2], ux[..., 1, 2] = -u[..., 2], u[..., 1], -u[..., 0]
    ux[..., 1, 0], ux[..., 2, 0], ux[..., 2, 1] = u[..., 2], -u[..., 1], u[..., 0]
    D = torch.einsum("tnka,tnab->tnkb", G, ux)
    H = torch.einsum("tnka,tnkb->nab", D, D)
    lam_min = torch.linalg.eigvalsh(H)[:, 0].clamp_min(1e-300)
    std = np.degrees((noise / torch.sqrt(lam_min)).numpy())
    samples = problem.active.sum(0).numpy().astype(int)
    flagged = [int(i) for i in np.nonzero((std > flag_deg) | (samples < min_samples))[0]]
    return std, samples, flagged


def orientation_errors_deg(estimate, truth) -> np.ndarray:
    """Geodesic angle (deg) between two rotation stacks ``(N, 3, 3)``."""
    a = torch.tensor(np.array(estimate, dtype=np.float64))
    b = torch.tensor(np.array(truth, dtype=np.float64))
    return np.degrees(geodesic_angle(a, b).numpy())


def _loss(pred: torch.Tensor, tau: torch.Tensor, kind: str) -> torch.Tensor:
    """``"mse"``: ``mean (τ̂ − τ)²``. ``"scale_free"``: the same after the best per-frame scale
    ``s_t = τ̂_t·τ_t / ‖τ̂_t‖²`` (only the direction of each predicted torque counts)."""
    if kind == "mse":
        return ((pred - tau) ** 2).mean()
    s = (pred * tau).sum(-1, keepdim=True) / (pred * pred).sum(-1, keepdim=True).clamp_min(1e-30)
    return ((s * pred - tau) ** 2).mean()


@dataclass
class _Mapping:
    """The CoP mapping's parameters as the fit holds them (0-dim float64 tensors, trainable per
    the config): ``log σ`` (σ in m, the spread), ``λ`` (used as ``|λ|``, the regularisation) and
    ``log g`` (the global force gain ``g``, 1 at the start)."""

    log_sigma: torch.Tensor
    lam: torch.Tensor
    log_gain: torch.Tensor

    @classmethod
    def start(cls, problem: FitProblem, cfg: FitConfig) -> "_Mapping":
        """``σ₀ = sigma_per_pitch · pitch``, ``λ₀ = cfg.lam``, ``g₀ = 1``."""
        sigma0 = cfg.sigma_per_pitch * problem.array.pitch
        return cls(torch.tensor(math.log(sigma0), dtype=torch.float64, requires_grad=cfg.learn_mapping),
                   torch.tensor(cfg.lam, dtype=torch.float64, requires_grad=cfg.learn_mapping),
                   torch.tensor(0.0, dtype=torch.float64, requires_grad=cfg.learn_gain))

    def trainable(self, cfg: FitConfig) -> list:
        """The parameters Adam moves besides the rotations: ``log σ, λ`` (``learn_mapping``), ``log g``
        (``learn_gain``)."""
        return ([self.log_sigma, self.lam] if cfg.learn_mapping else []) + ([self.log_gain] if cfg.learn_gain else [])

    def values(self) -> tuple[float, float, float]:
        """``(σ, |λ|, g)`` as floats."""
        return tuple(float(x.detach()) for x in (self.log_sigma.exp(), self.lam.abs(), self.log_gain.exp()))


def _predict(problem: FitProblem, R: torch.Tensor, mp: _Mapping, cfg: FitConfig) -> torch.Tensor:
    """``τ̂ (S, 4)`` (N·m, base frame) of the paper's CoP predictor at rotations ``R (N, 3, 3)``
    with the mapping ``mp`` and ``problem``'s points (:func:`.problem.predict_torques`; the
    force-sum mapping for ``mapping="sum"``); no gradient."""
    with torch.no_grad():
        return predict_torques(problem, R, mp.log_sigma.exp(), mp.lam.abs(), mp.log_gain.exp(),
                               "sum" if cfg.mapping == "sum" else None)


def _rms(problem: FitProblem, R: torch.Tensor, mp: _Mapping, cfg: FitConfig) -> float:
    """Torque RMS residual ``sqrt(mean_t,k (τ̂_tk − τ_tk)²)`` (N·m) of :func:`_predict`."""
    r = _predict(problem, R, mp, cfg) - problem.tau
    return float(torch.sqrt((r * r).mean()))


def _initial_rotations(problem: FitProblem, nominal: torch.Tensor, cfg: FitConfig) -> torch.Tensor:
    """The start ``(N, 3, 3)``: the nominal rotations, or the least-squares start
    (:func:`lstsq_rotations` at ``σ₀``, ``λ₀``, gain 1) for ``init="lstsq"``."""
    if cfg.init == "nominal":
        return nominal
    return lstsq_rotations(problem, nominal, cfg.sigma_per_pitch * problem.array.pitch, cfg.lam, 1.0, cfg.ridge,
                           cfg.mapping)


def _initial_gain(problem: FitProblem, R: torch.Tensor, mp: _Mapping, cfg: FitConfig) -> float:
    """The gain's least-squares value at rotations ``R``: ``τ̂`` is linear in ``g``, so with
    ``τ̂₁`` the prediction at ``g = 1``, ``g₀ = Σ τ̂₁·τ / Σ ‖τ̂₁‖²``."""
    with torch.no_grad():
        pred = predict_torques(problem, R, mp.log_sigma.exp(), mp.lam.abs(), torch.tensor(1.0, dtype=torch.float64),
                               "sum" if cfg.mapping == "sum" else None)
        return float((pred * problem.tau).sum() / (pred * pred).sum().clamp_min(1e-300))


def _round_spread(problem: FitProblem, mp: _Mapping, cfg: FitConfig):
    """What a round's steps pass to :func:`.problem.predict_torques` as ``spread``: ``"sum"``,
    ``None`` (recompute the spread: σ, λ are learnt), or — ``cop`` with σ, λ fixed, where the CoP
    force is linear in the rotated readings, ``f = Σ_i K M_iᵀ f_S,i`` — the design matrix
    ``X (4S, 9N)`` (:func:`_design_matrix`) computed once per round (same numbers, ~5x faster steps)."""
    if cfg.mapping == "cop" and not cfg.learn_mapping:
        return _design_matrix(problem, float(mp.log_sigma.detach().exp()), float(mp.lam.detach().abs()))
    return "sum" if cfg.mapping == "sum" else None


def _adam_rounds(problem: FitProblem, raw: torch.nn.Parameter, mp: _Mapping, cfg: FitConfig, progress=None):
    """``cfg.rounds`` rounds of ``cfg.steps`` full-batch Adam steps (lr ``cfg.lr``, a fresh
    optimiser per round) on the free matrices ``P = raw (N, 3, 3)`` (rotations ``SVD⁺(P)``) and the
    mapping's trainable parameters, minimising :func:`_loss` of the predicted against the tared
    torques. Before every round but the first the CoP points are re-estimated with the refined
    estimator at the current rotations and mapping. ``raw`` and ``mp`` move in place. Returns
    ``(problem at the last round's points, loss per step)``."""
    params = [raw] + mp.trainable(cfg)
    losses = []
    for rnd in range(int(cfg.rounds)):
        if rnd > 0:
            problem = problem.with_points(problem.refined_points(svd_project(raw.detach()),
                                                                 float(mp.log_sigma.detach().exp()),
                                                                 float(mp.lam.detach().abs())))
        opt = torch.optim.Adam(params, lr=cfg.lr)
        spread = _round_spread(problem, mp, cfg)
        for _ in range(int(cfg.steps)):
            opt.zero_grad()
            pred = predict_torques(problem, svd_project(raw), mp.log_sigma.exp(), mp.lam.abs(), mp.log_gain.exp(),
                                   spread)
            loss = _loss(pred, problem.tau, cfg.loss)
            loss.backward()
            if not all(bool(torch.isfinite(p.grad).all()) for p in params):
                raise ValueError(f"fit_orientations: non-finite gradient at step {len(losses)}")
            opt.step()
            losses.append(float(loss.detach()))
            if progress is not None:
                progress(len(losses) - 1, losses[-1])
    return problem, losses


def _joint_refinement(problem: FitProblem, R: torch.Tensor, sigma: float, lam: float, gain: float,
                      rms_adam: float, cfg: FitConfig, in_sample_check: bool = True):
    """The errors-in-variables stage (:func:`.joint_stage.joint_stage`) with model selection:
    the readings' models in turn (``"auto"``: the CoP mapping, then the parallel model) until one's
    reduced χ² is at most ``joint_chi2_max``. Returns ``(summary, stage output)``, the output
    ``None`` when even the last model's χ² exceeds it (the summary then says why, ``rejected``:
    the Adam fit is kept); the summary lists every model's χ² (``chi2_by_model``)."""
    models = ("cop", "parallel") if cfg.joint_model == "auto" else (cfg.joint_model,)
    tried = {}
    for model in models:
        out = joint_stage(problem, R, sigma, lam, gain, rms_adam, cfg, model, in_sample_check)
        tried[model] = out[4].get("chi2")
        if out[4].get("chi2") is None or out[4]["chi2"] <= cfg.joint_chi2_max:
            break
    out[4]["chi2_by_model"] = tried
    if out[4].get("chi2") is not None and out[4]["chi2"] > cfg.joint_chi2_max:
        joint = out[4]
        joint["rejected"] = (f"its reduced chi-square is {joint['chi2']:.2f} > {cfg.joint_chi2_max} "
                             f"(models tried: {tried}): neither the CoP mapping nor the parallel model "
                             f"explains the readings, so their consistency cannot be trusted")
        joint.pop("angle_std_deg", None)
        return joint, None
    return out[4], out


def _confidence(problem: FitProblem, R: torch.Tensor, sigma: float, lam: float, gain: float, noise: float,
                cfg: FitConfig, joint: dict):
    """``(angle_std_deg (N,), active_samples (N,), flagged)``: :func:`taxel_confidence` (per-taxel
    Gauss–Newton blocks at the torque noise ``noise``), unless the joint refinement left its own
    covariance (all couplings kept) in ``joint["angle_std_deg"]``, which is then taken (popped)
    and the taxels flagged by it."""
    std, samples, flagged = taxel_confidence(problem, R, sigma, lam, gain, noise, cfg.flag_deg, cfg.min_samples,
                                             cfg.mapping)
    if joint.get("angle_std_deg") is not None:
        std = np.asarray(joint.pop("angle_std_deg"))
        flagged = [int(i) for i in np.nonzero((std > cfg.flag_deg) | (samples < cfg.min_samples))[0]]
    return std, samples, flagged


def _rms_np(tau_hat: np.ndarray, tau: torch.Tensor) -> float:
    """Torque RMS residual (N·m) of predicted torques ``(S, 4)`` against ``tau``."""
    return float(np.sqrt(((tau_hat - tau.numpy()) ** 2).mean()))


def fit_orientations(problem: FitProblem, config: FitConfig | None = None, progress=None,
                     in_sample_check: bool = True) -> FitResult:
    """Fit the taxel rotations of ``problem`` (see the module docstring). ``progress``: an
    optional callable ``(step, loss)``. Deterministic given the config (its ``seed`` seeds
    torch's global generator for any stochastic kernels). ``in_sample_check=False`` (the
    cross-validation folds of :mod:`.validation`, judged on held-out frames only): where the
    joint stage's torque check on the fitted frames costs a per-frame solve (the symmetric
    model) it is not computed — ``tau_hat`` and ``tau_hat_nominal`` are ``None``, ``rms_after``
    and ``rms_nominal`` NaN; the rotations and everything else are the same."""
    cfg = config or FitConfig()
    cfg.validate()
    torch.manual_seed(cfg.seed)
    t0 = time.perf_counter()
    nominal = problem.array.rotations.clone()
    mp = _Mapping.start(problem, cfg)
    tau_hat_nominal = _predict(problem, nominal, mp, cfg).numpy()
    rms_nominal = _rms(problem, nominal, mp, cfg)
    init = _initial_rotations(problem, nominal, cfg)
    if cfg.learn_gain:  # start the gain at its least-squares value for the initial rotations
        g0 = _initial_gain(problem, init, mp, cfg)
        if g0 > 0:
            mp.log_gain = torch.tensor(math.log(g0), dtype=torch.float64, requires_grad=True)
    rms_init = _rms(problem, init, mp, cfg)
    raw = torch.nn.Parameter(init.clone())
    problem, losses = _adam_rounds(problem, raw, mp, cfg, progress)
    with torch.no_grad():
        R = svd_project(raw.detach())
    rms_after = _rms(problem, R, mp, cfg)
    sigma_f, lam_f, gain_f = mp.values()
    R_adam, joint, taxel_gains, tau_hat = R, {}, None, _predict(problem, R, mp, cfg).numpy()
    adam_problem = problem
    check = lambda X: _predict(adam_problem, X, mp, cfg).numpy()  # noqa: E731 — the torque check's predictor
    floor = 1.0
    rms_conf = rms_after  # the torque noise behind taxel_confidence's std
    if int(cfg.joint) > 0 and cfg.mapping == "cop":
        joint, out = _joint_refinement(problem, R, sigma_f, lam_f, gain_f, rms_after, cfg, in_sample_check)
        if out is not None:
            R, taxel_gains, gain_f, problem, joint, tau_hat, check = out
            own = joint.get("model") in ("parallel", "symmetric")  # its own torque check before the fit too
            if own:
                floor = math.sqrt(0.75)  # one magnitude per frame fitted: 3 of 4 dofs left
            if tau_hat is None:  # not computed (in_sample_check=False; the symmetric model's std is its own)
                rms_after, rms_nominal, tau_hat_nominal = math.nan, math.nan, None
            else:
                rms_after = rms_conf = _rms_np(tau_hat, problem.tau)
                if own:
                    tau_hat_nominal = check(nominal)
                    rms_nominal = _rms_np(tau_hat_nominal, problem.tau)
    std, samples, flagged = _confidence(problem, R, sigma_f, lam_f, gain_f, rms_conf, cfg, joint)
    return FitResult(rotations=R.numpy(), init_rotations=init.numpy(), nominal_rotations=nominal.numpy(),
                     loss=losses, rms_nominal=rms_nominal, rms_init=rms_init, rms_after=rms_after,
                     sigma=sigma_f, lam=lam_f, gain=gain_f, angle_std_deg=std, active_samples=samples,
                     flagged=flagged, seconds=time.perf_counter() - t0, config=cfg, counts=dict(problem.counts),
                     taxel_gains=taxel_gains, joint=joint, adam_rotations=R_adam.numpy(),
                     tau_hat_nominal=tau_hat_nominal, tau_hat=tau_hat, predictor=check, tau=problem.tau.numpy(),
                     floor_factor=floor)
