"""Never silently worse (issue 16, item 1): the fit is judged on held-out frames, and on a skin
whose response no mapping holds the calibration is rejected with the nominal rotations kept.

The skin is the independent elastic half-space of tests/calibration/halfspace.py (full
Boussinesq + Cerruti stress, cell integrals, per-axis gain error 10 %, crosstalk 5 %, offsets),
never used to tune an estimator; the accepted case is the project's own elastic layer."""

import numpy as np
import pytest
import yaml

from copskin.calibration.calibfile import apply_calibration
from copskin.calibration.dataset import save_recording
from copskin.calibration.orientation import FitConfig, fit_orientations, orientation_errors_deg
from copskin.calibration.problem import prepare
from copskin.calibration.synthetic import synthetic_recording
from copskin.calibration.validation import cross_validate, select_and_fit, subset
from copskin.cli import main

from .halfspace import halfspace_recording


@pytest.fixture(scope="module")
def halfspace_tip():
    return halfspace_recording("index_tip", T=300, idle=40, seed=0)


def test_default_fit_on_the_halfspace_skin_is_worse_than_nominal_and_rejected(halfspace_tip):
    rec, Rt, kin = halfspace_tip
    prob = prepare(rec, kinematics=kin)
    e_nom = np.median(orientation_errors_deg(prob.array.rotations_np, Rt))
    # the defect: the fit's in-sample residual falls while its rotations leave the truth
    res = fit_orientations(prob, FitConfig(joint=0))
    assert res.rms_after < 0.8 * res.rms_nominal
    assert np.median(orientation_errors_deg(res.rotations, Rt)) > 1.5 * e_nom
    sc = cross_validate(prob, FitConfig(joint=0), "paper-like", folds=4)
    assert not sc.accepted and "noise floor" in sc.reason and sc.ratio > 3.0
    assert len(sc.fold_rotations) == 1  # rejected after one fold: the rest could only add


def test_cli_rejects_and_keeps_nominal(tmp_path, capsys):
    """Every candidate is fitted and rejected (120 contact frames: the CLI's behaviour, not the
    fit's accuracy; measured on seeds 0–2 the closest candidate's held-out RMS is 4.4–6.4x the
    noise floor against an acceptance bound of 1.28x; 300 frames, 3.6x, cost 3x the CPU)."""
    rec, Rt, _ = halfspace_recording("index_tip", T=120, idle=40, seed=0)
    data = save_recording(rec, tmp_path / "half.h5")
    out = tmp_path / "rot.yaml"
    assert main(["calibrate", "fit", str(data), "--out", str(out), "--joint", "5"]) == 3
    err = capsys.readouterr().err
    assert "calibration rejected" in err and "noise floor" in err and len(err.strip().splitlines()) == 1
    d = yaml.safe_load(out.read_text())
    assert d["status"] == "rejected" and d["validation"]["chosen"] is None
    assert list(d["validation"]["candidates"]) == ["configured", "symmetric", "symmetric-gain", "taxel-gain", "paper",
                                                   "refined", "sum"]
    from copskin.tactile.xela import allegro_right

    tip = allegro_right()["index_tip"]
    np.testing.assert_allclose(np.asarray(d["rotations"]), tip.rotations_np, atol=1e-12)
    with pytest.raises(ValueError, match="was rejected"):
        apply_calibration(tip, out)


def test_accepted_fit_reports_heldout_uncertainty_of_the_right_size():
    """On the project's elastic layer the joint model reaches the noise floor on held-out
    frames; the reported spread (jackknife over folds, the model's std scaled by the held-out
    excess) is the size of the actual error, not 20x below it. 200 contact frames (measured,
    seeds 1–3: held-out 0.90–1.01x the noise floor, median error 0.52–0.62°, error / reported
    spread 0.62–0.86)."""
    rec, Rt, kin = synthetic_recording("index_tip", T=200, idle=40, response="kernel", tau_noise=0.002,
                                       taxel_noise=0.005, seed=1)
    prob = prepare(rec, kinematics=kin)
    sel = select_and_fit(prob, FitConfig(), names=("configured", "paper"), folds=3)
    assert sel.accepted and sel.chosen == "configured"
    assert sel.scores["configured"].ratio < 1.5
    assert "paper" not in sel.scores  # the first accepted wins: the rest is not scored
    e = orientation_errors_deg(sel.result.rotations, Rt)
    assert np.median(e) < 1.0
    ratio = np.median(e) / np.median(sel.angle_std_deg)
    assert 0.3 < ratio < 3.0, (np.median(e), np.median(sel.angle_std_deg))


def test_subset_and_bad_folds():
    rec, _, kin = synthetic_recording("index_tip", T=40, idle=20, seed=2)
    prob = prepare(rec, kinematics=kin)
    sub = subset(prob, np.arange(0, 40, 2))
    assert sub.num_samples == 20 and np.array_equal(sub.rows, prob.rows[::2])
    assert np.array_equal(sub.q, prob.q[::2]) and sub.torque_maps.shape == (20, 4, 3)
    with pytest.raises(ValueError, match="folds"):
        cross_validate(prob, FitConfig(), folds=1)
    with pytest.raises(ValueError, match="folds"):
        cross_validate(prob, FitConfig(), folds=30)
