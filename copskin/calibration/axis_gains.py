"""Per-axis reading gains of a module's taxels from the calibration recording's own readings
(issue 18, the bring-up step before the orientation fit).

**Why.** ``copskin hw check`` measures offsets and dead taxels, not gains; the client divides
counts by the nominal 700 counts/N on every axis. A taxel whose axes differ in sensitivity reads
``a = D R_iᵀ f`` with ``D = diag(g_x, g_y, g_z) / 700`` (the true gains over the nominal): not a
rotation, so the torque-based orientation fit cannot absorb it, and on the emulated world
(gains 700·U(0.8, 1.2) per axis) every candidate is rejected (docs/world.md).

**Model** (the joint refinement's ``parallel`` readings' model, :mod:`.joint`): in a contact
frame every taxel reads a scaled copy of the contact force, ``R_i D_i⁻¹ a_ti = κ_ti f_t`` —
an elastic layer whose kernel keeps the load's direction. Then per taxel the readings are a
linear image of one direction per frame, ``a_ti ∥ M_i d_t`` with ``M_i = D_i R_iᵀ`` and
``d_t = f_t / ‖f_t‖``. Given the frames' directions, each taxel's ``D_i`` (two numbers: geometric
mean 1) and ``R_i`` minimise the part of its readings across the direction the model predicts,
``Σ_t ‖(I − m̂ m̂ᵀ) a_ti‖²`` with ``m = D_i R_iᵀ d_t`` (the parallel model's reading residual, in the
readings' own space where the noise is; a few damped Gauss–Newton steps per taxel, numerical
Jacobian). (First in the sensor frame, ``‖(I − d dᵀ) R_i D_i⁻¹ a_ti‖``: that rewards gains that
shrink the noisy shear axes, and on the world's index tip it left 2.4 % RMS gain error against
1.9 % for a direct linear transform of ``a ∥ M d``.) The direction of a
frame is the consensus of its taxels, ``d_t ∝ Σ_i R_i D_i⁻¹ a_ti``: per-taxel gain and rotation
errors are independent across taxels and average out; the estimate is iterated (directions,
then every taxel's ``D_i, R_i``) from the nominal rotations and unit gains.

What the readings cannot give: each taxel's overall scale (``κ`` absorbs it: the gains are
normalised to a geometric mean of 1 per taxel, so a taxel's sensitivity as a whole stays nominal),
and a rotation common to all taxels (it moves the directions with them; the rotations are aligned
to the nominal ones as a whole, and the torque fit that follows pins them). (Centring the log
gains over the taxels per axis, against a stretch common to all taxels, was tried and made the
world's index tip worse: 2.4 → 3.2 % RMS.) The torques
are not used here.

**Judged on held-out frames.** ``K`` folds over the contact frames: gains and rotations fitted
on the others; on each held-out frame the directions come from its own readings at the fold's
gains and rotations, and the residual is the part of each reading across the direction predicted
for it, ``‖(I − m̂ m̂ᵀ) a_ti‖``, over the taxels whose reading exceeds
``min_reading`` (RMS per component, 2 per taxel). Compared with the same fit with the gains held
at 1 (rotations only): the gains are **accepted** when they lower the held-out residual by more
than ``min_gain`` (relative; default 5 %), the residual stays within ``max_floor_ratio`` (1.5) of
the reading noise ``σ_f`` (the idle frames' reading std) and the gains lie in ``[0.5, 2]``;
otherwise **rejected**: the model does not explain the readings (a response that does not keep
the load's direction, crosstalk) or the gains do not explain them better, and nothing is to be
written. (The 1.5: on the project's direction-keeping elastic layer the accepted residuals are
1.18–1.23× the noise, on the full Boussinesq–Cerruti traction 6×; the world's index tip, 1.33× at
unit gains under its true gains, had been seen when it was set.)
"""

from __future__ import annotations

from dataclasses import dataclass, field

import math

import numpy as np

from .problem import FitProblem

__all__ = ["AxisGainResult", "fit_axis_gains", "axis_gains_heldout"]


@dataclass
class AxisGainResult:
    """``gains (N, 3)``: per-axis reading gain relative to the client's (readings = ``gains`` ×
    what the client would read with the true gains; geometric mean 1 per taxel; 1 on dead
    taxels), ``rotations (N, 3, 3)`` from the readings (common rotation aligned to nominal),
    the held-out scores and the verdict."""

    gains: np.ndarray
    rotations: np.ndarray
    heldout_rms: float | None = None
    heldout_rms_unit: float | None = None
    floor: float | None = None
    accepted: bool = False
    reason: str = ""
    frames: int = 0
    taxel_frames: np.ndarray | None = None
    folds: list = field(default_factory=list)

    def summary(self) -> dict:
        return {"accepted": self.accepted, "reason": self.reason, "heldout_cross_rms_N": self.heldout_rms,
                "heldout_cross_rms_unit_gains_N": self.heldout_rms_unit, "reading_noise_N": self.floor,
                "contact_frames": self.frames,
                "gain_range": [float(self.gains.min()), float(self.gains.max())]}


def _project_so3(A: np.ndarray) -> np.ndarray:
    U, _, Vt = np.linalg.svd(A)
    d = np.sign(np.linalg.det(U @ Vt))
    return U @ np.diag([1.0, 1.0, d]) @ Vt


def _directions(a, use, R, D):
    """Consensus directions ``(S, 3)`` of the frames: ``Σ_i R_i D_i⁻¹ a_ti`` over used taxels."""
    c = np.einsum("nij,tnj->ti", R, np.where(use[..., None], a / D[None], 0.0))
    return c / np.maximum(np.linalg.norm(c, axis=1, keepdims=True), 1e-12)


def _expm(w: np.ndarray) -> np.ndarray:
    """Rodrigues: the rotation ``exp([w]×)``."""
    th = float(np.linalg.norm(w))
    K = np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])
    if th < 1e-12:
        return np.eye(3) + K
    return np.eye(3) + math.sin(th) / th * K + (1 - math.cos(th)) / th ** 2 * K @ K


def _across(a, d, R, D):
    """The part of readings ``a (T, 3)`` across the direction the model predicts for them,
    ``m = D Rᵀ d`` (``(I − m̂ m̂ᵀ) a``, in the readings' own units: the noise is on ``a``)."""
    m = (d @ R) * D
    m = m / np.maximum(np.linalg.norm(m, axis=1, keepdims=True), 1e-12)
    return a - m * np.einsum("ti,ti->t", a, m)[:, None]


def _taxel_residual(x, a, d, R, gains: bool):
    """Cross-direction residuals ``(T·3,)`` of one taxel at parameters ``x`` (module docstring):
    :func:`_across` at ``exp([ω]×) R`` and ``log D = (u₁, u₂, −u₁ − u₂)``; ``x = (ω, u)``."""
    u = x[3:] if gains else np.zeros(2)
    D = np.exp(np.array([u[0], u[1], -u[0] - u[1]]))
    return _across(a, d, _expm(x[:3]) @ R, D).reshape(-1)


def _taxel_map(a, d, R, D, gains: bool, steps: int = 3, fix_rotation: bool = False):
    """``(D (3,), R (3, 3))`` of one taxel from its readings ``a (T, 3)`` and the frames'
    directions ``d (T, 3)``: Gauss–Newton (Levenberg-damped, numerical Jacobian) on the parallel
    model's cross-direction residual from ``(D, R)``, ``D`` at geometric mean 1 (``gains=False``:
    ``D`` stays 1). A direct linear transform of ``a ∥ M d`` was tried first: with the directions
    in a narrow cone about the normal its smallest singular vector is near a rank-1 ``M`` (all
    readings along one direction), whose polar factor is arbitrary (a fold of synthetic
    presses came out 170 mN off)."""
    u0 = np.log(D)
    x = np.concatenate([np.zeros(3), [u0[0], u0[1]] if gains else np.zeros(2)])
    free = ([] if fix_rotation else [0, 1, 2]) + ([3, 4] if gains else [])
    if not free:
        return D, R
    n = len(free)
    r = _taxel_residual(x, a, d, R, gains)
    cost, mu = float(r @ r), 1e-3
    for _ in range(steps):
        J = np.empty((len(r), n))
        for c, k in enumerate(free):
            e = np.zeros(5)
            e[k] = 1e-6
            J[:, c] = (_taxel_residual(x + e, a, d, R, gains) - r) / 1e-6
        A, g = J.T @ J, J.T @ r
        for _ in range(6):
            step = np.zeros(5)
            step[free] = -np.linalg.solve(A + mu * np.diag(np.diag(A) + 1e-12), g)
            # the search stays within log-gains of ±0.7 (gains 0.5..2 per free axis; the third follows):
            # the residual is scale-free in D, so a skin the model does not hold can run a gain off
            step[3:] = np.clip(x[3:] + step[3:], -0.7, 0.7) - x[3:]
            r_new = _taxel_residual(x + step, a, d, R, gains)
            if float(r_new @ r_new) < cost:
                x, r, cost, mu = x + step, r_new, float(r_new @ r_new), mu * 0.3
                break
            mu *= 10.0
        else:
            break
    u = x[3:] if gains else np.zeros(2)
    return np.exp(np.array([u[0], u[1], -u[0] - u[1]])), _expm(x[:3]) @ R


def _align_common(R, R0):
    """``R`` turned as a whole onto ``R0`` (the rotation ``Q`` minimising ``Σ ‖Q R_i − R0_i‖``)."""
    Q = _project_so3(np.einsum("nij,nkj->ik", R0, R))
    return np.einsum("ij,njk->nik", Q, R)


def fit_axis_gains(problem: FitProblem, iterations: int = 8, min_reading: float | None = None,
                   rows: np.ndarray | None = None, gains: bool = True, min_frames: int = 20,
                   rotations=None) -> AxisGainResult:
    """Per-axis gains and rotations of the problem's live taxels from the contact frames ``rows``
    (default all) by the direction-consensus iteration of the module docstring, returned on the
    whole module (dead taxels: gain 1, nominal rotation). ``min_reading`` (N): a taxel's reading
    enters where its norm exceeds it (default ``max(0.05, 10 σ_f)``); a taxel with fewer than
    ``min_frames`` such frames keeps gain 1 and its nominal rotation. ``rotations (N, 3, 3)`` (whole
    module; e.g. a torque fit's): held fixed instead of fitted from the readings, which pin them
    only to ≈ 3° (the torques to ≈ 0.2°); only the gains are fitted."""
    a = problem.forces_t.numpy()
    rows = np.arange(len(a)) if rows is None else np.asarray(rows)
    a = a[rows]
    sf = problem.counts.get("idle_taxel_std") or 0.005
    thr = max(0.05, 10.0 * sf) if min_reading is None else float(min_reading)
    use = np.linalg.norm(a, axis=-1) > thr
    R0 = problem.array.rotations_np.copy()
    fixed = rotations is not None
    if fixed:
        Rf = np.asarray(rotations, dtype=np.float64)
        if Rf.shape != problem.nominal_module_rotations.shape:
            raise ValueError(f"rotations: expected shape {problem.nominal_module_rotations.shape}, got {Rf.shape}")
        R0 = Rf[problem.live].copy()
    N = a.shape[1]
    R, D = R0.copy(), np.ones((N, 3))
    ok = use.sum(0) >= min_frames
    for _ in range(int(iterations)):
        d = _directions(a, use, R, D)
        for i in np.nonzero(ok)[0]:
            t = use[:, i]
            D[i], R[i] = _taxel_map(a[t, i], d[t], R[i], D[i], gains, fix_rotation=fixed)
        if not fixed:
            R[ok] = _align_common(R[ok], R0[ok])
    full_D = np.ones((problem.nominal_module_rotations.shape[0], 3))
    full_D[problem.live] = D
    full_R = problem.nominal_module_rotations.copy()
    full_R[problem.live] = R
    tf = np.zeros(full_D.shape[0], dtype=np.int64)
    tf[problem.live] = use.sum(0)
    return AxisGainResult(gains=full_D, rotations=full_R, frames=len(rows), taxel_frames=tf, floor=float(sf))


def _cross_rms(problem, rows, res_live_D, res_live_R, thr):
    a = problem.forces_t.numpy()[rows]
    use = np.linalg.norm(a, axis=-1) > thr
    d = _directions(a, use, res_live_R, res_live_D)
    sq = np.concatenate([(_across(a[use[:, i], i], d[use[:, i]], res_live_R[i], res_live_D[i]) ** 2).sum(-1)
                         for i in range(a.shape[1])])
    return float(sq.sum()), int(use.sum()) * 2


#: the held-out residual must stay within this factor of the reading noise for the model to hold
MAX_FLOOR_RATIO = 1.5


def axis_gains_heldout(problem: FitProblem, folds: int = 4, seed: int = 0, iterations: int = 8,
                       min_reading: float | None = None, min_gain: float = 0.05,
                       bounds=(0.5, 2.0), max_floor_ratio: float = MAX_FLOOR_RATIO, rotations=None) -> AxisGainResult:
    """:func:`fit_axis_gains` on all contact frames, judged by ``folds``-fold cross-validation
    against the same fit with unit gains (module docstring); ``accepted`` and ``reason`` say the
    verdict."""
    S = problem.num_samples
    if folds < 2 or S < 2 * folds:
        raise ValueError(f"folds: expected 2 <= folds <= {S // 2} (contact frames {S}), got {folds}")
    sf = problem.counts.get("idle_taxel_std") or 0.005
    thr = max(0.05, 10.0 * sf) if min_reading is None else float(min_reading)
    perm = np.random.default_rng(seed).permutation(S)
    live = problem.live
    tot = {True: [0.0, 0], False: [0.0, 0]}
    per_fold = []
    for k in range(folds):
        test = perm[k::folds]
        train = np.setdiff1d(perm, test)
        row = {}
        for g in (True, False):
            r = fit_axis_gains(problem, iterations, thr, rows=train, gains=g, rotations=rotations)
            s, m = _cross_rms(problem, test, r.gains[live], r.rotations[live], thr)
            tot[g][0] += s
            tot[g][1] += m
            row["gains" if g else "unit"] = float(np.sqrt(s / max(m, 1)))
        per_fold.append(row)
    res = fit_axis_gains(problem, iterations, thr, rotations=rotations)
    res.heldout_rms = float(np.sqrt(tot[True][0] / max(tot[True][1], 1)))
    res.heldout_rms_unit = float(np.sqrt(tot[False][0] / max(tot[False][1], 1)))
    res.folds = per_fold
    lo, hi = bounds
    gl = res.gains[live]
    drop = 1.0 - res.heldout_rms / max(res.heldout_rms_unit, 1e-300)
    if not (gl.min() >= lo and gl.max() <= hi):
        res.accepted, res.reason = False, (f"gains outside [{lo:g}, {hi:g}] ({gl.min():.3f}..{gl.max():.3f}): not a "
                                           f"taxel's sensitivity; the readings' model does not hold")
    elif res.heldout_rms > max_floor_ratio * sf:
        res.accepted, res.reason = False, (f"held-out cross-direction residual {res.heldout_rms * 1e3:.2f} mN with the "
                                           f"gains is {res.heldout_rms / sf:.2f}x the reading noise {sf * 1e3:.2f} mN "
                                           f"(bound {max_floor_ratio:g}x): the readings do not keep the load's "
                                           f"direction, so per-axis gains cannot be read from them")
    elif drop <= min_gain:
        res.accepted, res.reason = False, (f"held-out cross-direction residual {res.heldout_rms * 1e3:.2f} mN with the "
                                           f"gains against {res.heldout_rms_unit * 1e3:.2f} mN without ({drop:+.1%}, "
                                           f"need > {min_gain:.0%}): the gains do not explain unseen readings better")
    else:
        res.accepted, res.reason = True, (f"held-out cross-direction residual {res.heldout_rms * 1e3:.2f} mN with the "
                                          f"gains against {res.heldout_rms_unit * 1e3:.2f} mN without ({drop:+.1%}); "
                                          f"reading noise {sf * 1e3:.2f} mN")
    return res
