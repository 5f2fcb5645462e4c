"""End-to-end checks. The consistent-model case (readings from the mapping itself) bounds
what the fit's machinery reaches; the MuJoCo-collected Boussinesq case is a response neither
joint model describes (the kernel response: tests/calibration/test_joint.py; numbers in
docs/calibration.md)."""

import numpy as np
import pytest
import torch

from copskin.calibration.orientation import FitConfig, fit_orientations, orientation_errors_deg
from copskin.calibration.problem import prepare
from copskin.calibration.synthetic import synthetic_recording


def test_demo_stage_small(tmp_path):
    """The demo judges both fits on held-out frames as `calibrate fit` does and never shows a
    rotation the tool would refuse: at 108 contact frames the held-out folds are too small for
    the CoP-mapping fit to reach the noise floor, so it reports the nominal rotations."""
    from rich.console import Console

    from copskin.cli.demo.taxel_orientations import demo_stage

    out = demo_stage(tmp_path, Console(file=open(tmp_path / "log.txt", "w")), samples=120)  # >= 10 idle frames
    assert not out["accepted"] and out["chosen"] is None and out["rms_after"] is None
    assert out["fitted_median_deg"] == out["nominal_median_deg"]
    assert "rejected" in (tmp_path / "log.txt").read_text()
    assert out["elastic_accepted"] == (out["elastic_chosen"] is not None)
    if not out["elastic_accepted"]:
        assert out["elastic_median_deg"] == out["elastic_nominal_median_deg"]


@pytest.mark.slow
def test_demo_stage_accepts_the_paper_simulation_fit(tmp_path):
    """At the demo's 600 presses (540 contact frames) the joint model's fit on the paper's own
    simulated readings (cop_to_taxels of MuJoCo's contact) is accepted on held-out frames
    (measured 1.07x the floor; 1.95x, rejected, while the held-out predictor used the
    recording's rotation-invariant points) with ~0.15 deg median error."""
    from rich.console import Console

    from copskin.cli.demo.taxel_orientations import demo_stage

    out = demo_stage(tmp_path, Console(file=open(tmp_path / "log.txt", "w")))
    assert out["accepted"] and out["chosen"] == "configured"
    assert out["fitted_median_deg"] < 0.3 and out["rms_after"] < out["rms_nominal"]
    assert (tmp_path / "calibration_taxels.png").exists()


@pytest.mark.slow
@pytest.mark.parametrize("module, med, p95", [("index_tip", 0.3, 0.5), ("index_middle", 0.3, 0.5)])
def test_consistent_full_size(module, med, p95):
    """Measured with the joint refinement: tip 0.11 / 0.15°, phalanx 0.14 / 0.18° (Adam alone,
    3 rounds: 0.98 / 1.80° and 2.43 / 5.28°)."""
    torch.set_num_threads(1)
    rec, Rt, kin = synthetic_recording(module, T=2400, idle=100, tau_noise=0.002, taxel_noise=0.005)
    res = fit_orientations(prepare(rec, kinematics=kin), FitConfig())
    e = orientation_errors_deg(res.rotations, Rt)
    assert np.median(e) < med and np.percentile(e, 95) < p95, (np.median(e), np.percentile(e, 95))
    assert res.residual_drop > 2.5
    assert res.rms_after < 1.2 * res.counts["idle_tau_rms"]
    assert not res.warnings()


@pytest.mark.slow
def test_mujoco_boussinesq_full_size_is_reported_unreliable():
    """2400 presses in MuJoCo, Boussinesq–Cerruti readings: neither the CoP mapping nor the
    parallel model explains them and the fit says so (warnings, flagged taxels) instead of
    returning silent numbers."""
    from copskin.calibration.collect import CollectConfig, collect
    from copskin.calibration.response import ElasticLayer

    torch.set_num_threads(1)
    col = collect(CollectConfig(samples=2400, seed=0, layer=ElasticLayer(kind="boussinesq")))
    res = fit_orientations(prepare(col.recording), FitConfig())
    assert res.rms_after < res.rms_nominal
    assert res.warnings() and "rejected" in res.joint
    e = orientation_errors_deg(res.rotations, col.true_rotations)
    assert len(e) == 30 and np.isfinite(e).all()
