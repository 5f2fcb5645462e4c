"""The symmetric readings' model (copskin/calibration/symmetric.py; issue 16, item 2): its basis
obeys the symmetry it is built on, it recovers rotations from readings it generated itself
(round trip), and on readings of a response it was not fitted to — the project's own
Boussinesq–Cerruti layer (its development family) and the independent half-space of
tests/calibration/halfspace.py (never used to develop it) — it calibrates and is accepted by the
held-out check only when its held-out torques are at the noise."""

import math

import numpy as np
import pytest
import torch

from copskin.calibration.joint import JointConfig
from copskin.calibration.orientation import FitConfig, orientation_errors_deg
from copskin.calibration.problem import prepare
from copskin.calibration.symmetric import basis_forces, fit_symmetric, model_forces, solve_frames
from copskin.calibration.synthetic import synthetic_recording
from copskin.calibration.validation import candidate_configs, select_and_fit
from copskin.tactile import xela
from copskin.tactile.rotations import random_rotation


def _rot_about(axis, angle):
    a = torch.as_tensor(axis, dtype=torch.float64)
    a = a / a.norm()
    K = torch.tensor([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]], dtype=torch.float64)
    return torch.eye(3, dtype=torch.float64) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


def test_basis_is_equivariant_about_the_taxel_normal_and_exact_at_its_centre():
    # one taxel at the origin with normal z; loads anywhere: rotating load point and force about z
    # rotates the reading (any coefficients), and a reflection through a plane containing z mirrors it
    pos, nrm = torch.zeros(1, 3, dtype=torch.float64), torch.tensor([[0.0, 0.0, 1.0]], dtype=torch.float64)
    g = torch.Generator().manual_seed(0)
    coef = torch.randn(basis_forces(torch.zeros(1, 3, dtype=torch.float64), torch.ones(1, 3, dtype=torch.float64),
                                    pos, nrm, 1.0).shape[-1], generator=g, dtype=torch.float64)
    ls = torch.zeros(1, dtype=torch.float64)
    p = torch.randn(20, 3, generator=g, dtype=torch.float64) * 0.8
    f = torch.randn(20, 3, generator=g, dtype=torch.float64)
    Q = _rot_about([0, 0, 1], 0.7)
    a = model_forces(p, f, coef, ls, pos, nrm, 1.0)[:, 0]
    b = model_forces(p @ Q.T, f @ Q.T, coef, ls, pos, nrm, 1.0)[:, 0]
    assert torch.allclose(b, a @ Q.T, atol=1e-12)
    M = torch.diag(torch.tensor([1.0, -1.0, 1.0], dtype=torch.float64))  # reflection y → −y
    c = model_forces(p @ M, f @ M, coef, ls, pos, nrm, 1.0)[:, 0]
    assert torch.allclose(c, a @ M, atol=1e-12)
    # a load on the taxel's own point reads α n (n·F) + β (F − n (n·F)) with α, β the centre gains
    p0 = torch.zeros(1, 3, dtype=torch.float64)
    B = basis_forces(p0, f[:1], pos, nrm, 1.0)[0, 0]  # (3, K)
    n = nrm[0]
    nf = n * (n @ f[0])
    assert torch.count_nonzero(B[:, 2 * B.shape[1] // 5:]) == 0  # the radial tensors vanish at d = 0
    J = B.shape[1] // 5
    assert torch.allclose(B[:, 0], nf) and torch.allclose(B[:, J], f[0] - nf)


def test_round_trip_on_readings_made_by_the_model():
    module, T = "index_middle", 300
    arr = xela.allegro_right()[module]
    g = torch.Generator().manual_seed(4)
    p = arr.sample_surface(T, g)
    from copskin.tactile.surface import idw_normal

    n = idw_normal(p, arr.positions, arr.normals, 1e-7)
    t = torch.randn(T, 3, generator=g, dtype=torch.float64)
    t = t - n * (t * n).sum(-1, keepdim=True)
    F = (0.3 + 1.7 * torch.rand(T, 1, generator=g, dtype=torch.float64)) * (n + 0.3 * t)
    pos, nrm = arr.geometry(torch.float64)
    K = basis_forces(p[:1], F[:1], pos, nrm, float(arr.pitch)).shape[-1]
    J = K // 5
    coef = torch.zeros(K, dtype=torch.float64)
    coef[1], coef[J + 1] = 0.8, 0.5  # normal and shear gains on the second profile
    coef[2 * J + 1], coef[3 * J + 1], coef[4 * J + 1] = 0.1, 0.4, 0.3  # radial terms
    fs = model_forces(p, F, coef, torch.zeros(arr.num_taxels, dtype=torch.float64), pos, nrm, float(arr.pitch))
    Rt = random_rotation((arr.num_taxels,), math.radians(30), g) @ arr.rotations
    rng = np.random.default_rng(0)
    from copskin.calibration.dataset import CalibrationRecording, finger_of_module
    from copskin.calibration.kinematics import ModuleKinematics

    kin = ModuleKinematics(module)
    q = np.tile([0.0, 0.3, 0.3, 0.3], (T + 30, 1))
    tau = np.concatenate([np.einsum("tkj,tj->tk", kin.torque_maps(q[:T], p.numpy()), F.numpy()), np.zeros((30, 4))])
    tau = tau + 0.002 * rng.standard_normal(tau.shape)
    ft = np.concatenate([torch.einsum("nba,tnb->tna", Rt, fs).numpy(), np.zeros((30, arr.num_taxels, 3))])
    ft = ft + 0.005 * rng.standard_normal(ft.shape)
    rec = CalibrationRecording(q=q, tau=tau, taxel_forces=ft, time=np.arange(T + 30) * 0.05, module=module,
                               finger=finger_of_module(module))
    prob = prepare(rec, kinematics=kin)
    res = fit_symmetric(prob, prob.array.rotations, JointConfig(iterations=40))
    e = orientation_errors_deg(res.rotations.numpy(), Rt.numpy())
    assert np.median(e) < 0.5 and e.max() < 1.5, e
    assert 0.8 < res.chi2 < 1.2
    # the readings-only solve of each frame recovers the force (the model's own readings, true rotations)
    f_hat, _ = solve_frames(prob, Rt, coef, np.ones(arr.num_taxels), 0.005)
    rel = (f_hat - F[torch.as_tensor(prob.rows)]).norm(dim=-1) / F[torch.as_tensor(prob.rows)].norm(dim=-1)
    assert float(rel.median()) < 0.02


def test_calibrates_the_projects_boussinesq_layer_where_no_other_model_holds():
    # the development family: response.py's full Boussinesq–Cerruti traction (readings not parallel
    # to the load); the parallel and CoP models' χ² are far above 1 there (docs/calibration.md)
    rec, Rt, kin = synthetic_recording("index_middle", T=360, idle=40, response="boussinesq", tau_noise=0.002,
                                       taxel_noise=0.005, seed=1)
    prob = prepare(rec, kinematics=kin)
    e0 = np.median(orientation_errors_deg(prob.array.rotations_np, Rt))
    res = fit_symmetric(prob, prob.array.rotations, JointConfig(iterations=40))
    e = orientation_errors_deg(res.rotations.numpy(), Rt)
    assert e0 > 10 and np.median(e) < 1.0 and np.percentile(e, 95) < 1.5, (e0, np.median(e))
    assert res.chi2 < 1.2


def _selected_and_accepted(T):
    rec, Rt, kin = synthetic_recording("index_middle", T=T, idle=40, response="boussinesq", tau_noise=0.002,
                                       taxel_noise=0.005, seed=2)
    prob = prepare(rec, kinematics=kin)
    sel = select_and_fit(prob, FitConfig(), names=("configured", "symmetric", "taxel-gain"), folds=3)
    assert not sel.scores["configured"].accepted
    assert sel.chosen == "symmetric", sel.reasons()
    e = orientation_errors_deg(sel.result.rotations, Rt)
    assert np.median(e) < 1.0
    assert "taxel-gain" not in sel.scores  # the first accepted wins


def test_symmetric_candidate_is_selected_and_accepted_on_the_boussinesq_layer_short():
    """240 contact frames (measured, seeds 2 / 3: configured 2.1x the noise floor, rejected;
    symmetric 1.12x / 1.05x against the bound 1.19x, accepted; median 0.20 / 0.23°)."""
    _selected_and_accepted(240)


@pytest.mark.slow
def test_symmetric_candidate_is_selected_and_accepted_on_the_boussinesq_layer():
    _selected_and_accepted(360)


def test_taxel_gain_is_skipped_when_configured_ended_in_the_parallel_model():
    # the project's elastic layer: the parallel model holds (χ² ≈ 1); a bound below 1 rejects it anyway
    rec, Rt, kin = synthetic_recording("index_tip", T=240, idle=40, response="kernel", tau_noise=0.002,
                                       taxel_noise=0.005, seed=0)
    prob = prepare(rec, kinematics=kin)
    sel = select_and_fit(prob, FitConfig(), names=("configured", "taxel-gain"), folds=3, accept_ratio=0.5)
    c, t = sel.scores["configured"], sel.scores["taxel-gain"]
    assert c.kinds == ("parallel",) and not c.accepted
    assert t.skipped and not t.accepted and "repeats configured" in t.reason


def test_candidate_configs_name_the_new_mappings():
    c = candidate_configs(FitConfig(), ["symmetric", "symmetric-gain"])
    assert c["symmetric"].joint_model == "symmetric" and c["symmetric"].gains == "none" and c["symmetric"].steps == 0
    assert c["symmetric-gain"].gains == "taxel"
    with pytest.raises(ValueError, match="symmetric"):
        FitConfig(joint_model="symmetrical").validate()


def test_never_worse_than_nominal_on_the_independent_halfspace():
    # the held-out family (tests/calibration/halfspace.py, clean: no shear, gain, crosstalk, offsets),
    # never used to develop the model: whatever the selection returns is no worse than nominal
    from .halfspace import halfspace_recording

    # 180 contact frames: measured accepted (held-out RMS 1.02x the noise floor, bound 1.19x),
    # median 0.19° against nominal 15.6°, so the comparison below is the fit's (300 frames: 0.96x,
    # 0.27°, 1.6x the CPU)
    rec, Rt, kin = halfspace_recording("index_middle", T=180, idle=40, seed=3, shear=0.0, gain_err=0.0,
                                       crosstalk=0.0, offset=0.0)
    prob = prepare(rec, kinematics=kin)
    e0 = orientation_errors_deg(prob.array.rotations_np, Rt)
    sel = select_and_fit(prob, FitConfig(), names=("symmetric",), folds=3)
    got = sel.result.rotations if sel.accepted else prob.array.rotations_np
    e = orientation_errors_deg(got, Rt)
    assert np.median(e) <= np.median(e0) and np.percentile(e, 95) <= np.percentile(e0, 95)
    sc = sel.scores["symmetric"]
    assert sc.accepted == (sc.rms <= sc.bound * sc.floor and sc.rms < sc.rms_nominal)
