"""Held-out validation of an orientation fit: cross-validation over frames, model selection
across torque mappings, and the decision whether the result may be used (issue 16).

A fit's own residual and curvature judge it by its own model. On a skin whose response the
mapping does not hold, the fit lowers the in-sample torque residual by rotating the taxels
away from the truth (the default fit returned rotations 3–5× worse than nominal with exit 0 on
an elastic half-space skin). So every candidate mapping is judged on frames it was not fitted
on, and the result is used only when it explains those frames' torques to their noise floor and
better than the nominal rotations do.

**Cross-validation.** The contact frames are split into ``K`` folds (a seeded permutation).
For fold ``k`` the candidate is fitted on the other folds (rotations ``R^(k)``, its gains and
points) and predicts the held-out frames' torques ``τ̂_t`` with its own torque predictor
(:func:`heldout_predict`); the nominal rotations are scored with the same predictor, with the
mapping's global gain refitted by least squares at the nominal rotations on the training folds.
The joint CoP model places each frame's contact point as a latent of its fit; its held-out
predictor places it by the refined estimator on the held-out readings alone at the fold's
rotations (never from the held-out torques). (It used the recording's rotation-invariant
points before, which the joint model does not use: on the paper's own simulated presses —
``cop_to_taxels`` readings of MuJoCo's contact — that put the held-out RMS at 1.95× the floor
and rejected a fit of 0.15° median error, `copskin demo`'s calibration stage; with the readings'
points 1.07×.)
Held-out RMS over all frames ``e = sqrt(mean_t,k (τ̂_tk − τ_tk)²)``, for the fit and for nominal.
Folds stop early once the squared errors so far already put ``e`` above the acceptance bound
(the rest can only add; ``e`` is then over the folds run): a skin the mapping does not hold
costs one fold.

**Noise floor.** ``σ_τ`` the idle frames' torque RMS about their tare
(:func:`.problem.prepare`), times ``√(3/4)`` for the parallel model's predictor (it fits one
magnitude per frame on the held-out torques themselves). A candidate is **accepted** when its
held-out residual is consistent with noise alone, ``e ≤ b · floor``, and ``e < e_nominal`` (it
predicts unseen frames better than nominal). The bound is a ``z``-sigma test (``accept_z``, 3)
on the two estimates' own sampling error: ``b = 1 + z sqrt(1/(2 M_idle) + 1/(2 M_ho))`` with
``M_idle = 4 n_idle`` and ``M_ho = 4 S`` (× 3/4 for the parallel model) the squared terms
behind the floor and ``e`` (the relative std of an RMS of ``M`` Gaussian terms is
``1/sqrt(2M)``): ≈ 1.08 for 240 idle and 2160 contact frames, 1.19 for 40 and 300.
``accept_ratio`` replaces ``b`` by a fixed ratio. (First this was a fixed 1.5, the ratio above
which :meth:`FitResult.warnings` says the mapping does not explain the torques; on the
independent half-space skin that let through fits at 1.2–1.5× the floor with errors up to 2×
nominal on the phalanx, so the bound is now the statistical one — a change made *after* seeing
that skin's results, docs/calibration.md.) The fold fits skip their in-sample torque check
(``fit_orientations(..., in_sample_check=False)``: for the symmetric model two per-frame solves
of every training frame, unused here). ``taxel-gain`` is not scored when every fold of
``configured`` ended in the parallel model (which has no gains: it would repeat ``configured``).
The ``symmetric`` candidates (:mod:`.symmetric`) predict like the parallel model (the readings'
direction and point, the torques' magnitude; floor × √(3/4)). The first accepted candidate in the order given wins (``configured``, the
joint model, first): among models that all reach the floor the held-out torques cannot rank
them — where the nominal residual is itself near the floor (a phalanx patch) the paper's CoP
fit scored 2.60 against the joint model's 2.85 mN·m at 13° against 0.1° error — and the joint
model uses the readings' consistency, which the torques do not see. With none accepted the
calibration is **rejected** and the nominal rotations stand.

**Uncertainty.** Per taxel the grouped jackknife over the folds,
``σ_i = sqrt((K − 1)/K · Σ_k θ_ik²)`` with ``θ_ik`` the angle between ``R_i^(k)`` and the
full-data rotation, and the model's own worst-axis std scaled by the held-out excess,
``σ_model,i · max(1, e / floor)``; the larger of the two is reported (degrees).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
import torch

from copskin.tactile.rotations import geodesic_angle

from .joint_stage import direction_predict, symmetric_predict
from .orientation import FitConfig, FitResult, fit_orientations, predict_torques
from .problem import FitProblem

__all__ = ["CANDIDATES", "candidate_configs", "subset", "heldout_predict", "CVScore", "Selection",
           "cross_validate", "select_and_fit"]

#: the mappings compared by held-out torque residual (``configured``: the fit the flags describe)
CANDIDATES = ("configured", "symmetric", "symmetric-gain", "taxel-gain", "paper", "refined", "sum")


def candidate_configs(configured: FitConfig, names=CANDIDATES) -> dict:
    """``{name: FitConfig}``: ``configured`` as given; ``paper`` the paper's plain recipe (CoP
    force at the rotation-invariant point, 100 Adam steps, no gain, no joint refinement, no tare
    correction); ``refined`` the same with a global gain and three rounds of refined CoP points;
    ``sum`` the force-sum mapping ``f = g Σ_i R_i f_T,i`` with a global gain; ``taxel-gain``
    the configured fit with a learned gain per taxel in the joint model (``gains="taxel"``: the
    free similarity ``s_i R_i``, :mod:`.joint`); ``symmetric`` the symmetry-constrained learned
    response of :mod:`.symmetric` from the nominal rotations (no Adam stage; at least 40
    Levenberg–Marquardt iterations; no χ² gate: the held-out check decides), ``symmetric-gain``
    the same with a learned gain per taxel (the issue's "learned per-taxel gain" in a model
    where a gain means something: the parallel model absorbs any gain into its free scales)."""
    base = dict(steps=configured.steps, lr=configured.lr, seed=configured.seed, flag_deg=configured.flag_deg,
                min_samples=configured.min_samples, tau_noise=configured.tau_noise,
                taxel_noise=configured.taxel_noise)
    sym = FitConfig(**{**base, "steps": 0}, joint=max(int(configured.joint), 40), joint_model="symmetric", gains="none",
                    joint_chi2_max=math.inf, tare_correction=configured.tare_correction)
    table = {"configured": configured,
             "symmetric": sym,
             "symmetric-gain": replace(sym, gains="taxel"),
             "taxel-gain": replace(configured, gains="taxel"),
             "paper": FitConfig(**base, joint=0, learn_gain=False, tare_correction=False, rounds=1),
             "refined": FitConfig(**base, joint=0, learn_gain=True, tare_correction=False, rounds=3),
             "sum": FitConfig(**base, joint=0, learn_gain=True, mapping="sum", tare_correction=False)}
    unknown = [n for n in names if n not in table]
    if unknown:
        raise ValueError(f"mapping candidates: unknown {unknown}; expected names from {list(table)}")
    return {n: table[n] for n in names}


def subset(problem: FitProblem, idx: np.ndarray) -> FitProblem:
    """The problem restricted to contact frames ``idx`` (tare groups and counts kept)."""
    t = torch.as_tensor(np.asarray(idx, dtype=np.int64))
    return replace(problem, forces_t=problem.forces_t[t], active=problem.active[t], points=problem.points[t],
                   torque_maps=problem.torque_maps[t], tau=problem.tau[t], rows=problem.rows[idx],
                   counts=dict(problem.counts), q=None if problem.q is None else problem.q[idx],
                   tare_group=None if problem.tare_group is None else problem.tare_group[idx])


def _kind(res: FitResult) -> str:
    j = res.joint
    if j.get("model") and not j.get("rejected") and not j.get("skipped"):
        return j["model"]
    return "sum" if res.config.mapping == "sum" else "cop-adam"


def heldout_predict(res: FitResult, test: FitProblem, rotations) -> np.ndarray:
    """``τ̂ (S_test, 4)`` of ``res``'s torque predictor on other frames at ``rotations (N, 3, 3)``:
    the parallel model's readings direction with a per-frame magnitude
    (:func:`.joint_stage.direction_predict`), the joint CoP model with its taxel gains, or the
    Adam fit's mapping (CoP or force sum) with its σ, λ and global gain, at ``test``'s points."""
    R = torch.tensor(np.array(rotations, dtype=np.float64))
    kind = _kind(res)
    f64 = lambda x: torch.tensor(float(x), dtype=torch.float64)  # noqa: E731
    with torch.no_grad():
        if kind == "parallel":
            return direction_predict(test, R)
        if kind == "symmetric":
            j = res.joint
            return symmetric_predict(test, R, np.asarray(j["coef"]), np.asarray(j["symmetric_gains"]), j["taxel_noise"])
        if kind == "cop":
            s = torch.as_tensor(np.asarray(res.taxel_gains), dtype=torch.float64)
            Rs = s[:, None, None] * R
            return predict_torques(_joint_points(test, Rs, res), Rs, f64(res.sigma), f64(res.lam), f64(1.0)).numpy()
        spread = "sum" if kind == "sum" else None
        return predict_torques(test, R, f64(res.sigma), f64(res.lam), f64(res.gain), spread).numpy()


def _joint_points(test: FitProblem, rotations: torch.Tensor, res: FitResult) -> FitProblem:
    """``test`` with the joint CoP model's points: the refined estimator on its readings rotated by
    ``rotations`` (readings only, never the held-out torques), as the joint model places each
    frame's contact in the fit (its per-frame point is a latent there). Without a hand model to
    recompute the torque maps, the recording's own points."""
    if test.kinematics is None or test.q is None:
        return test
    return test.with_points(test.refined_points(rotations, res.sigma, res.lam))


def _nominal_predict(res: FitResult, train: FitProblem, test: FitProblem, nominal) -> np.ndarray:
    """The nominal rotations through the same predictor, its global gain refitted on ``train``."""
    kind = _kind(res)
    if kind in ("parallel", "symmetric"):
        return heldout_predict(res, test, nominal)
    R = torch.tensor(np.array(nominal, dtype=np.float64))
    if kind == "cop":  # the joint model's predictor places the points from the readings, at these rotations
        train, test = _joint_points(train, R, res), _joint_points(test, R, res)
    spread = "sum" if kind == "sum" else None
    one = torch.tensor(1.0, dtype=torch.float64)
    s, lam = torch.tensor(res.sigma, dtype=torch.float64), torch.tensor(res.lam, dtype=torch.float64)
    with torch.no_grad():
        p = predict_torques(train, R, s, lam, one, spread)
        g = float((p * train.tau).sum() / (p * p).sum().clamp_min(1e-300))
        return predict_torques(test, R, s, lam, torch.tensor(g, dtype=torch.float64), spread).numpy()


@dataclass
class CVScore:
    """Held-out torque RMS (N·m) of a candidate and of the nominal rotations under its predictor,
    the noise floor it is judged against, the fold rotations ``(K, N, 3, 3)``, and the decision."""

    name: str
    rms: float
    rms_nominal: float
    floor: float | None
    fold_rotations: np.ndarray
    accepted: bool = False
    reason: str = ""
    bound: float | None = None
    kinds: tuple = ()
    skipped: bool = False

    @property
    def ratio(self) -> float:
        return self.rms / self.floor if self.floor else math.inf


def cross_validate(problem: FitProblem, config: FitConfig, name: str = "configured", folds: int = 4,
                   seed: int = 0, accept_ratio: float | None = None, accept_z: float = 3.0) -> CVScore:
    """``K``-fold cross-validation of one candidate (module docstring). The torque noise is the
    idle frames' (``problem.counts["idle_tau_rms"]``), or ``config.tau_noise`` when given (then
    its own sampling error is taken as nil)."""
    if int(folds) < 2:
        raise ValueError(f"folds: expected >= 2 for a held-out check, got {folds}")
    S = problem.num_samples
    if S < 2 * int(folds):
        raise ValueError(f"folds: {folds} folds of {S} contact frames leave fewer than 2 per fold")
    perm = np.random.default_rng(seed).permutation(S)
    parts = np.array_split(perm, int(folds))
    err = np.zeros((S, 4))
    err_nom = np.zeros((S, 4))
    Rs = []
    floor_factor = 1.0
    kinds: set = set()
    nominal = problem.array.rotations_np
    noise = config.tau_noise or problem.counts.get("idle_tau_rms")
    n_idle = 0 if config.tau_noise else int(problem.counts.get("idle") or 0)
    stop_ratio = accept_ratio if accept_ratio is not None else 1.0 + accept_z * math.sqrt(
        (0.5 / (4 * n_idle) if n_idle else 0.0) + 0.5 / (3 * S))
    done = 0
    for k, test_idx in enumerate(parts):
        if noise and done and (err ** 2).sum() / (4 * S) > (stop_ratio * noise) ** 2:
            break  # rejected whatever the remaining folds give (their errors only add): stop early
        done += len(test_idx)
        train_idx = np.sort(np.concatenate([parts[j] for j in range(len(parts)) if j != k]))
        train, test = subset(problem, train_idx), subset(problem, np.sort(test_idx))
        res = fit_orientations(train, config, in_sample_check=False)  # judged on the held-out frames only
        Rs.append(res.rotations)
        tau = test.tau.numpy()
        err[np.sort(test_idx)] = heldout_predict(res, test, res.rotations) - tau
        err_nom[np.sort(test_idx)] = _nominal_predict(res, train, test, nominal) - tau
        kinds.add(_kind(res))
        if _kind(res) in ("parallel", "symmetric"):
            floor_factor = math.sqrt(0.75)
    floor = noise * floor_factor if noise else None
    seen = np.concatenate(parts[:len(Rs)])
    score = CVScore(name=name, rms=float(np.sqrt((err[seen] ** 2).mean())),
                    rms_nominal=float(np.sqrt((err_nom[seen] ** 2).mean())),
                    floor=floor, fold_rotations=np.stack(Rs), kinds=tuple(sorted(kinds)))
    if floor is None:
        score.reason = ("no idle frames to measure the torque noise floor (record the hand at rest too, or give "
                        "the torque noise)")
    if accept_ratio is not None:
        bound = float(accept_ratio)
    else:
        m_ho = 4 * len(seen) * (0.75 if floor_factor < 1 else 1.0)
        bound = 1.0 + accept_z * math.sqrt((0.5 / (4 * n_idle) if n_idle else 0.0) + 0.5 / m_ho)
    score.bound = bound
    if floor is None:
        pass
    elif score.rms > bound * floor:
        score.reason = (f"held-out torque RMS {score.rms * 1e3:.2f} mN·m is {score.ratio:.2f}x the noise floor "
                        f"{floor * 1e3:.2f} mN·m (consistent with noise up to {bound:.3f}x): the mapping does not "
                        f"explain the torques")
    elif not score.rms < score.rms_nominal:
        score.reason = (f"held-out torque RMS {score.rms * 1e3:.2f} mN·m is not below the nominal rotations' "
                        f"{score.rms_nominal * 1e3:.2f} mN·m")
    else:
        score.accepted = True
    return score


@dataclass
class Selection:
    """The outcome of :func:`select_and_fit`: the chosen candidate's full-data fit (``None``
    when every candidate was rejected), every candidate's score, the per-taxel std (deg) from
    held-out data, and ``accepted``."""

    result: FitResult | None
    chosen: str | None
    scores: dict = field(default_factory=dict)
    angle_std_deg: np.ndarray | None = None
    fits: dict = field(default_factory=dict)

    @property
    def accepted(self) -> bool:
        return self.result is not None

    def summary(self) -> dict:
        return {"chosen": self.chosen, "accepted": self.accepted,
                "candidates": {n: {"heldout_rms_Nm": s.rms, "heldout_rms_nominal_Nm": s.rms_nominal,
                                   "noise_floor_Nm": s.floor, "bound": s.bound, "accepted": s.accepted,
                                   "reason": s.reason}
                               for n, s in self.scores.items()}}

    def reasons(self) -> str:
        return "; ".join(f"{n}: {s.reason}" for n, s in self.scores.items() if not s.accepted)


def jackknife_std_deg(fold_rotations: np.ndarray, full: np.ndarray) -> np.ndarray:
    """Grouped-jackknife std (deg) per taxel, ``sqrt((K−1)/K Σ_k θ_ik²)`` (module docstring)."""
    K = len(fold_rotations)
    a = torch.tensor(np.array(fold_rotations, dtype=np.float64))
    th = geodesic_angle(a, torch.tensor(np.array(full, dtype=np.float64))[None].expand_as(a))
    return np.degrees(np.sqrt((K - 1) / K * (th.numpy() ** 2).sum(0)))


def select_and_fit(problem: FitProblem, configured: FitConfig, names=CANDIDATES, folds: int = 4, seed: int = 0,
                   accept_ratio: float | None = None, accept_z: float = 3.0) -> Selection:
    """Score every candidate by cross-validation, fit the best accepted one on all frames and
    attach its held-out uncertainty; ``result`` is ``None`` when none is accepted. Candidates
    after the first accepted one are not scored (absent from ``scores``)."""
    scores = {}
    for n, cfg in candidate_configs(configured, names).items():
        c = scores.get("configured")
        if n == "taxel-gain" and c is not None and c.kinds == ("parallel",):
            # gains do not enter the parallel model (its free scales absorb any): the same fit again
            scores[n] = replace(c, name=n, accepted=False, skipped=True,
                                reason="not scored: it repeats configured (its folds all ended in the parallel "
                                       "model, which has no gains)")
            continue
        scores[n] = cross_validate(problem, cfg, n, folds, seed, accept_ratio, accept_z)
        if scores[n].accepted:
            break  # the first accepted wins: the later candidates need not be scored
    ok = [n for n, s in scores.items() if s.accepted]
    if not ok:
        return Selection(None, None, scores)
    best = ok[0]  # the first accepted, in the order given (the fullest model first)
    res = fit_orientations(problem, candidate_configs(configured, [best])[best])
    jk = jackknife_std_deg(scores[best].fold_rotations, res.rotations)
    model = np.nan_to_num(np.asarray(res.angle_std_deg, dtype=np.float64), nan=0.0) * max(1.0, scores[best].ratio)
    return Selection(res, best, scores, np.maximum(jk, model), {best: res})
