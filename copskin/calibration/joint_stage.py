"""The joint (errors-in-variables) stage of :func:`copskin.calibration.orientation.fit_orientations`:
run :func:`copskin.calibration.joint.refine_joint` from the Adam fit with one readings' model and
compute the torque check of its result (the paper's CoP predictor for the ``cop`` model, a
force-sum predictor with a learned gain field for the ``parallel`` model)."""

from __future__ import annotations

import numpy as np
import torch

from .orientation import FitConfig, predict_torques
from .problem import FitProblem

__all__ = ["joint_stage", "sum_predict"]


def sum_predict(problem: FitProblem, R: torch.Tensor, ridge: float = 1e-3) -> np.ndarray:
    """Force-sum predictor with a gain field: ``τ̂_t = C_t g(p_t) Σ_i R_i f_T,i``, ``g(p) = Σ_j c_j
    φ_j(p)`` with ``φ_j`` the normalised Gaussian weights (σ 0.75 pitch) of the taxels at the point,
    ``c`` by least squares (ridge toward their mean). Exact for a response that keeps the load's
    direction (``f_i = κ_i(p) F``: the sum is ``F Σ_i κ_i(p)``) once ``g ≈ 1/Σ_i κ_i``, which the
    field learns — from the torques, no force sensor, on any skin."""
    with torch.no_grad():
        a = problem.array
        pos = a.positions.to(torch.float64)
        f_sum = torch.einsum("nij,tnj->ti", R, problem.forces_t)  # (S, 3)
        v = torch.einsum("tkj,tj->tk", problem.torque_maps, f_sum)  # (S, 4): τ per unit gain
        d2 = ((problem.points[:, None, :] - pos[None]) ** 2).sum(-1)
        phi = torch.exp(-d2 / (2 * (0.75 * a.pitch) ** 2))
        phi = phi / phi.sum(-1, keepdim=True).clamp_min(1e-300)  # (S, N)
        X = (phi[:, None, :] * v[:, :, None]).reshape(-1, a.num_taxels)  # (4S, N)
        y = problem.tau.reshape(-1)
        xtx = X.T @ X
        g0 = float((X.sum(-1) * y).sum() / (X.sum(-1) ** 2).sum().clamp_min(1e-300))
        mu = ridge * float(torch.diagonal(xtx).mean())
        c = torch.linalg.solve(xtx + mu * torch.eye(a.num_taxels, dtype=X.dtype), X.T @ y + mu * g0)
        return (X @ c).reshape(-1, 4).numpy()


def joint_stage(problem: FitProblem, R: torch.Tensor, sigma: float, lam: float, gain: float, rms_adam: float,
                 cfg: FitConfig, model: str = "cop"):
    """The errors-in-variables refinement from the Adam fit (:func:`copskin.calibration.joint.refine_joint`).
    Returns ``(rotations, taxel gains (N,), global gain, problem at the refined points, summary,
    predicted torques (S, 4))``: the paper's CoP predictor (the same as the nominal residual's)
    at the refined rotations, gains and points (see the comment below for far-off points). Skipped, and said so, when the noise
    levels are neither given nor measurable (no idle frames)."""
    from .joint import JointConfig, refine_joint

    sf = cfg.taxel_noise or problem.counts.get("idle_taxel_std")
    st = cfg.tau_noise or problem.counts.get("idle_tau_rms") or rms_adam
    if not sf:
        skipped = {"skipped": "the taxel noise is unknown (no idle frames); give --taxel-noise"}
        with torch.no_grad():
            tau_hat = predict_torques(problem, R, torch.tensor(sigma, dtype=torch.float64),
                                      torch.tensor(lam, dtype=torch.float64), torch.tensor(gain, dtype=torch.float64))
        return R, None, gain, problem, skipped, tau_hat.numpy()
    parallel = model == "parallel"
    jc = JointConfig(iterations=int(cfg.joint), gains="none" if parallel else cfg.gains, tau_noise=st,
                     taxel_noise=sf, sigma_per_pitch=sigma / problem.array.pitch, model=model,
                     point_prior_pitch=0.02 if parallel else 1.0)
    jr = refine_joint(problem, R, gain, jc)
    Rj, s = jr.rotations, jr.gains
    # the torque check at the joint points, except where one lies more than a quarter pitch off the
    # taxel surface (a weak contact the data do not pin; the paper's CoP force is ill-conditioned
    # there): the tactile core's refined point at the calibrated rotations and gains instead
    pts = jr.points
    off = (pts - problem.array.project_to_surface(pts)).norm(dim=-1) > 0.25 * problem.array.pitch
    if bool(off.any()):
        pts = torch.where(off.unsqueeze(-1), problem.refined_points(s[:, None, None] * Rj, sigma, lam), pts)
    problem = problem.with_points(pts)
    with torch.no_grad():
        tau_hat = predict_torques(problem, s[:, None, None] * Rj, torch.tensor(sigma, dtype=torch.float64),
                                  torch.tensor(lam, dtype=torch.float64), torch.tensor(1.0, dtype=torch.float64))
    summary = dict(model=model, off_surface_points=int(off.sum()), iterations=jr.iterations, cost=[float(c) for c in jr.cost], tau_noise=jr.tau_noise,
                   taxel_noise=jr.taxel_noise, rms_tau=jr.rms_tau, rms_taxel=jr.rms_taxel, chi2=jr.chi2,
                   gains=cfg.gains, rms_adam=rms_adam, angle_std_deg=jr.angle_std_deg.tolist())
    g = float(s.mean()) if cfg.gains == "global" and not parallel else 1.0
    return Rj, s.numpy(), g, problem, summary, tau_hat.numpy()
