"""The joint (errors-in-variables) stage of :func:`copskin.calibration.orientation.fit_orientations`:
run :func:`copskin.calibration.joint.refine_joint` from the Adam fit with one readings' model and
compute the torque check of its result (the paper's CoP predictor for the ``cop`` model, a
readings' direction with the torques' magnitude for the ``parallel`` model)."""

from __future__ import annotations

import numpy as np
import torch

from .fit_config import FitConfig
from .joint import JointConfig, refine_joint
from .joint_model import magnitudes_along
from .problem import FitProblem, predict_torques

__all__ = ["joint_stage", "direction_predict"]


def direction_predict(problem: FitProblem, R: torch.Tensor) -> np.ndarray:
    """The parallel model's torque predictor: the readings give the force's direction, the
    torques its magnitude. ``d_t = Σ_i R_i f_T,i / ‖·‖``, ``τ̂_t = m_t C_t d_t`` with ``m_t`` the
    least-squares magnitude ``(C_t d_t)·τ_t / ‖C_t d_t‖²``. Exact for a response that keeps the
    load's direction (``f_i = κ_i(p) F``, any ``κ``): no gain or spread is assumed, as in the
    parallel model itself. One magnitude per frame is fitted, so pure noise leaves an RMS of
    ``σ_τ √(3/4)``."""
    with torch.no_grad():
        f_sum = torch.einsum("nij,tnj->ti", torch.as_tensor(R, dtype=torch.float64), problem.forces_t)
        m, v = magnitudes_along(problem.torque_maps, f_sum, problem.tau)
        return (m[:, None] * v).numpy()


def joint_stage(problem: FitProblem, R: torch.Tensor, sigma: float, lam: float, gain: float, rms_adam: float,
                 cfg: FitConfig, model: str = "cop", in_sample_check: bool = True):
    """The errors-in-variables refinement from the Adam fit (:func:`copskin.calibration.joint.refine_joint`).
    Returns ``(rotations, taxel gains (N,), global gain, problem at the refined points, summary,
    predicted torques (S, 4), predictor)``: the torque check's predictor (rotations → ``τ̂``) and
    its torques at the refined rotations — for ``cop`` the paper's CoP predictor (the same as
    the nominal residual's) with the refined gains and points (see the comment below for far-off
    points), for ``parallel`` :func:`direction_predict`. Skipped, and said so, when the noise
    levels are neither given nor measurable (no idle frames). ``in_sample_check=False``: the
    symmetric model's predicted torques are not computed (``None``; they cost a per-frame solve
    of every fitted frame, :func:`symmetric_predict`, and cross-validation's fold fits, judged on
    held-out frames only, do not use them); the other models' are always computed (cheap)."""
    sf = cfg.taxel_noise or problem.counts.get("idle_taxel_std")
    st = cfg.tau_noise or problem.counts.get("idle_tau_rms") or rms_adam
    sig_t, lam_t = torch.tensor(sigma, dtype=torch.float64), torch.tensor(lam, dtype=torch.float64)

    def cop_check(prob, scale, g):
        def predictor(X):
            with torch.no_grad():
                return predict_torques(prob, scale * X, sig_t, lam_t, torch.tensor(g, dtype=torch.float64)).numpy()
        return predictor

    if not sf:
        skipped = {"skipped": "the taxel noise is unknown (no idle frames); give --taxel-noise"}
        predictor = cop_check(problem, 1.0, gain)
        return R, None, gain, problem, skipped, predictor(R), predictor
    if model == "symmetric":
        return _symmetric_stage(problem, R, st, sf, rms_adam, cfg, in_sample_check)
    parallel = model == "parallel"
    jc = JointConfig(iterations=int(cfg.joint), gains="none" if parallel else cfg.gains, tau_noise=st,
                     taxel_noise=sf, sigma_per_pitch=sigma / problem.array.pitch, model=model,
                     point_prior_pitch=0.02 if parallel else 1.0, tare=bool(cfg.tare_correction))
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
    final = problem
    predictor = (lambda X: direction_predict(final, X)) if parallel else cop_check(final, s[:, None, None], 1.0)
    summary = dict(model=model, off_surface_points=int(off.sum()), iterations=jr.iterations, cost=[float(c) for c in jr.cost], tau_noise=jr.tau_noise,
                   taxel_noise=jr.taxel_noise, rms_tau=jr.rms_tau, rms_taxel=jr.rms_taxel, chi2=jr.chi2,
                   gains=cfg.gains, rms_adam=rms_adam, angle_std_deg=jr.angle_std_deg.tolist(),
                   tare_offset_Nm=None if jr.tare_offset is None else jr.tare_offset.tolist(), tare_note=jr.tare_note)
    g = float(s.mean()) if cfg.gains == "global" and not parallel else 1.0
    return Rj, s.numpy(), g, problem, summary, predictor(Rj), predictor


def symmetric_predict(problem: FitProblem, R, coef, gains, taxel_noise: float) -> np.ndarray:
    """The symmetric model's torque predictor (:mod:`.symmetric`): each frame's force direction and
    point from its readings alone at rotations ``R`` (:func:`.symmetric.solve_frames`), the magnitude
    from the torques by least squares per frame, ``τ̂_t = m_t C(p_t) d_t`` — as
    :func:`direction_predict`, so pure noise leaves ``σ_τ √(3/4)``; the magnitude is not taken from
    the readings, whose absolute gain a skin holds less well than its directions."""
    from .symmetric import solve_frames, torque_maps_at

    with torch.no_grad():
        f, p = solve_frames(problem, R, coef, gains, taxel_noise)
        m, v = magnitudes_along(torque_maps_at(problem, p), f, problem.tau)
        return (m[:, None] * v).numpy()


def _symmetric_stage(problem: FitProblem, R: torch.Tensor, st: float, sf: float, rms_adam: float, cfg: FitConfig,
                     in_sample_check: bool = True):
    """The symmetric readings' model (:func:`.symmetric.fit_symmetric`) from ``R``; same outputs as
    :func:`joint_stage`, with the model's coefficients and gains in the summary (``coef``,
    ``taxel_gains``) for the held-out predictor (:func:`symmetric_predict`); the predicted torques
    ``None`` without ``in_sample_check``."""
    from .symmetric import fit_symmetric

    jc = JointConfig(iterations=int(cfg.joint), tau_noise=st, taxel_noise=sf, tare=bool(cfg.tare_correction))
    jr = fit_symmetric(problem, R, jc, gains=cfg.gains == "taxel")
    Rj, s = jr.rotations, jr.gains
    coef = jr.coef.numpy()
    final = problem.with_points(jr.points)

    def predictor(X):
        return symmetric_predict(final, X, coef, s.numpy(), sf)

    summary = dict(model="symmetric", iterations=jr.iterations, cost=[float(c) for c in jr.cost], tau_noise=jr.tau_noise,
                   taxel_noise=jr.taxel_noise, rms_tau=jr.rms_tau, rms_taxel=jr.rms_taxel, chi2=jr.chi2,
                   gains=cfg.gains, rms_adam=rms_adam, angle_std_deg=jr.angle_std_deg.tolist(), coef=coef.tolist(),
                   symmetric_gains=s.numpy().tolist(),
                   tare_offset_Nm=None if jr.tare_offset is None else jr.tare_offset.tolist(), tare_note=jr.tare_note)
    return Rj, s.numpy(), 1.0, final, summary, predictor(Rj) if in_sample_check else None, predictor
