"""The symmetric model's cost (issue 16, "the selection's cost"): its closed-form Jacobian agrees
with central differences of the model to their own error, and the fit, the per-frame solve and
the cross-validation do the work they are meant to do — counted in model evaluations (each
one evaluation of the loads' geometry about every taxel, :func:`copskin.calibration.symmetric._geometry`)
and per-frame solves, not in seconds, so a loaded machine cannot make these fail or pass. The
code before this (Jacobians by differences: eleven evaluations per linearisation, nine per
per-frame iteration; an in-sample solve of every fitted frame twice per fold) fails them."""

import numpy as np
import pytest
import torch

from copskin.calibration import symmetric as sm
from copskin.calibration.joint import JointConfig
from copskin.calibration.orientation import FitConfig, fit_orientations
from copskin.calibration.problem import prepare
from copskin.calibration.synthetic import synthetic_recording
from copskin.calibration.validation import candidate_configs, cross_validate
from copskin.tactile import xela


@pytest.fixture(scope="module")
def problem():
    rec, Rt, kin = synthetic_recording("index_middle", T=160, idle=40, response="boussinesq", tau_noise=0.002,
                                       taxel_noise=0.005, seed=1)
    return prepare(rec, kinematics=kin)


def _counting(monkeypatch, module, name):
    calls = []
    inner = getattr(module, name)

    def wrapped(*a, **k):
        calls.append(1)
        return inner(*a, **k)

    monkeypatch.setattr(module, name, wrapped)
    return calls


def test_closed_form_jacobian_matches_central_differences():
    arr = xela.allegro_right()["index_tip"]  # the curved tip: z ≠ 0, all three z orders matter
    pos, nrm = arr.geometry(torch.float64)
    h = float(arr.pitch)
    g = torch.Generator().manual_seed(0)
    S = 40
    p = arr.sample_surface(S, g) + 0.3 * h * torch.randn(S, 3, generator=g, dtype=torch.float64)
    f = torch.randn(S, 3, generator=g, dtype=torch.float64)
    coef = torch.randn(5 * len(sm.WIDTHS) * sm.Z_ORDERS, generator=g, dtype=torch.float64)
    ls = 0.2 * torch.randn(arr.num_taxels, generator=g, dtype=torch.float64)
    J = sm._model_jacobian(p, f, coef, ls, pos, nrm, h)
    # G f is the model's reading
    Gf = (J[..., :3] @ f[:, None, :, None])[..., 0]
    assert torch.allclose(Gf, sm.model_forces(p, f, coef, ls, pos, nrm, h), rtol=0, atol=1e-12)
    # the point part against differences: their error falls as the step squared (so it is theirs)
    errs = []
    for step in (1e-4, 1e-5):
        old = sm.FD
        sm.FD = step
        try:
            Jd = sm._model_jacobian_fd(p, f, coef, ls, pos, nrm, h)
        finally:
            sm.FD = old
        assert torch.allclose(J[..., :3], Jd[..., :3], rtol=0, atol=1e-12 * float(Jd[..., :3].abs().max()))
        errs.append(float((J[..., 3:] - Jd[..., 3:]).abs().max() / Jd[..., 3:].abs().max()))
    assert errs[0] < 1e-3 and 50 < errs[0] / errs[1] < 200, errs


def test_fit_evaluates_the_model_once_per_linearisation_and_trial(problem, monkeypatch):
    geo = _counting(monkeypatch, sm, "_geometry")
    trials = _counting(monkeypatch, sm, "schur_step")
    res = sm.fit_symmetric(problem, problem.array.rotations, JointConfig(iterations=8, tare=False))
    assert res.iterations >= 3
    # the start's basis and residuals, one per linearisation (each iteration and the covariance's),
    # one per trial step; before: eleven per linearisation
    assert len(geo) == 2 + (res.iterations + 1) + len(trials), (len(geo), res.iterations, len(trials))


def test_per_frame_solve_evaluates_the_model_twice_per_iteration(problem, monkeypatch):
    res = sm.fit_symmetric(problem, problem.array.rotations, JointConfig(iterations=3, tare=False))
    geo = _counting(monkeypatch, sm, "_geometry")
    sm.solve_frames(problem, res.rotations, res.coef, res.gains, res.taxel_noise, iterations=6)
    assert len(geo) == 3 + 1 + 2 * 6  # the start (G at three unit forces, its cost), then Jacobian + cost


def test_cross_validation_solves_only_the_heldout_frames(problem, monkeypatch):
    cfg = candidate_configs(FitConfig(), ["symmetric"])["symmetric"]
    cfg = FitConfig(**{**cfg.__dict__, "joint": 4})
    solves = _counting(monkeypatch, sm, "solve_frames")
    sc = cross_validate(problem, cfg, "symmetric", folds=3, accept_ratio=1e9)  # a bound that never stops early
    assert len(sc.fold_rotations) == 3
    assert len(solves) == 2 * 3  # per fold: the fit's and the nominal rotations' held-out torques
    # a fold's fit without its in-sample check: the same rotations, the check left out, said so
    a = fit_orientations(problem, cfg, in_sample_check=False)
    b = fit_orientations(problem, cfg)
    assert np.array_equal(a.rotations, b.rotations) and np.array_equal(a.angle_std_deg, b.angle_std_deg)
    assert a.tau_hat is None and np.isnan(a.rms_after) and b.tau_hat is not None and np.isfinite(b.rms_after)
