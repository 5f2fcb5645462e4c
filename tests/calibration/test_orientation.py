import numpy as np
import pytest
import torch

from copskin.calibration.calibfile import apply_calibration, load_calibration, save_calibration
from copskin.calibration.orientation import FitConfig, fit_orientations, orientation_errors_deg, predict_torques
from copskin.calibration.problem import prepare
from copskin.tactile.rotations import svd_project

from .conftest import synthetic_recording


@pytest.fixture(scope="module")
def consistent():
    """Readings from the mapping's own model, exact torques: the fit must find the truth."""
    torch.set_num_threads(1)
    rec, Rt, kin = synthetic_recording(T=500, idle=40)
    return rec, Rt, prepare(rec, kinematics=kin)


def test_recovers_rotations_on_consistent_data(consistent):
    rec, Rt, prob = consistent
    res = fit_orientations(prob, FitConfig(steps=100, rounds=3))
    e = orientation_errors_deg(res.rotations, Rt)
    e0 = orientation_errors_deg(res.nominal_rotations, Rt)
    assert np.median(e0) > 8.0
    assert np.median(e) < 1.0 and np.percentile(e, 95) < 3.0, (np.median(e), np.percentile(e, 95))
    assert res.residual_drop > 10.0
    assert abs(res.gain - 1.0) < 0.02


def test_tare_removes_gravity(consistent):
    rec, Rt, prob = consistent
    # true rotations + true mapping: tared torques match the model without the gravity offset
    res_pred = predict_torques(prob.with_points(prob.refined_points(torch.from_numpy(Rt), 0.75 * prob.array.pitch, 0.01)),
                               torch.from_numpy(Rt), torch.tensor(0.75 * prob.array.pitch, dtype=torch.float64),
                               torch.tensor(0.01, dtype=torch.float64), torch.tensor(1.0, dtype=torch.float64))
    assert float((res_pred - prob.tau).pow(2).mean().sqrt()) < 2e-3
    grav = np.array([0.0, -0.036, -0.015, -0.003])  # the constant offset of the synthetic recording
    np.testing.assert_allclose(prob.tau.numpy(), rec.tau[prob.rows] - grav, atol=1e-12)


def test_finite_gradients_from_nominal_and_reproducible(consistent):
    _, _, prob = consistent
    raw = torch.nn.Parameter(prob.array.rotations.clone())
    s = torch.tensor(0.75 * prob.array.pitch, dtype=torch.float64)
    loss = (predict_torques(prob, svd_project(raw), s, torch.tensor(0.01, dtype=torch.float64),
                            torch.tensor(1.0, dtype=torch.float64)) - prob.tau).pow(2).mean()
    loss.backward()
    assert torch.isfinite(raw.grad).all() and raw.grad.abs().sum() > 0
    # reproducible through both stages (Adam rounds, then the joint refinement): 3 of the joint's
    # default 30 iterations show any unseeded randomness as well as 30 do
    a = fit_orientations(prob, FitConfig(steps=10, rounds=2, seed=3, joint=3))
    b = fit_orientations(prob, FitConfig(steps=10, rounds=2, seed=3, joint=3))
    assert a.joint is not None and a.joint == b.joint, (a.joint, b.joint)
    np.testing.assert_array_equal(a.rotations, b.rotations)
    assert a.loss == b.loss


def test_lstsq_init_beats_nominal(consistent):
    _, Rt, prob = consistent
    # joint=0: the initial and nominal residuals and rotations are computed before the joint
    # refinement, which (rejected on these readings) leaves them as they are
    res = fit_orientations(prob, FitConfig(init="lstsq", steps=0, rounds=1, joint=0))
    assert res.rms_init < 0.7 * res.rms_nominal
    assert np.median(orientation_errors_deg(res.init_rotations, Rt)) < np.median(orientation_errors_deg(res.nominal_rotations, Rt))


def test_flags_unexcited_taxels():
    rec, Rt, kin = synthetic_recording(T=300, idle=30, region=12, seed=1)
    prob = prepare(rec, kinematics=kin)
    res = fit_orientations(prob, FitConfig(steps=30, rounds=1, joint=0))  # flags come from excitation
    arr = prob.array
    far = [i for i in range(arr.num_taxels) if np.linalg.norm(arr.positions_np[i] - arr.positions_np[12]) > 2.2 * arr.pitch]
    assert set(far) <= set(res.flagged)
    assert 12 not in res.flagged
    # flagged taxels are still reported (all N rotations come back)
    assert res.rotations.shape == (arr.num_taxels, 3, 3)


def test_degenerate_recordings():
    rec, _, kin = synthetic_recording(T=100, idle=10)
    idle_only = rec.__class__(**{**rec.__dict__, "taxel_forces": rec.taxel_forces * 0.0})
    with pytest.raises(ValueError, match="no frame has a taxel force above"):
        prepare(idle_only, kinematics=kin)
    no_idle = rec.__class__(**{**rec.__dict__, "taxel_forces": rec.taxel_forces[:100], "q": rec.q[:100],
                                "tau": rec.tau[:100], "time": rec.time[:100]})
    with pytest.raises(ValueError, match="no idle"):
        prepare(no_idle, kinematics=kin)
    moved = rec.__class__(**{**rec.__dict__, "q": rec.q + np.r_[np.zeros((100, 4)), np.full((10, 4), 0.1)]})
    with pytest.raises(ValueError, match="nearest idle frame"):
        prepare(moved, kinematics=kin)
    one_point = synthetic_recording(T=100, idle=10, region=5, seed=2)
    r1 = one_point[0]
    pts = r1.taxel_forces.copy()
    pts[:100] = pts[:1]  # every contact identical: one point only
    r1 = r1.__class__(**{**r1.__dict__, "taxel_forces": pts})
    with pytest.warns(UserWarning, match="within"):
        prepare(r1, kinematics=one_point[2])


def test_yaml_round_trip_loads_into_tactile_core(tmp_path, consistent):
    _, Rt, prob = consistent
    res = fit_orientations(prob, FitConfig(steps=5, rounds=1, joint=0))  # any fit's output round-trips
    p = save_calibration(tmp_path / "r.yaml", "index_tip", res.rotations, angle_std_deg=res.angle_std_deg,
                         active_samples=res.active_samples, flagged=res.flagged, extra={"residual": res.rms_after})
    d = load_calibration(p)
    assert d["confidence"][0]["taxel"] == 0 and "angle_std_deg" in d["confidence"][0]
    arr = apply_calibration(prob.array, p)
    np.testing.assert_allclose(arr.rotations_np, res.rotations, atol=1e-12)
    from copskin.tactile import xela

    with pytest.raises(ValueError, match="not 'middle_tip'"):
        apply_calibration(xela.allegro_right()["middle_tip"], p)
