"""The errors-in-variables refinement (copskin/calibration/joint.py): exact on noise-free
consistent data, recovers reading gains, and meets the issue's check on MuJoCo-collected
presses whose readings come from the CoP mapping (the paper's simulated observations)."""

import math

import numpy as np
import pytest
import torch

from copskin.calibration.joint import JointConfig, refine_joint
from copskin.calibration.orientation import FitConfig, fit_orientations, orientation_errors_deg
from copskin.calibration.problem import prepare
from copskin.calibration.synthetic import synthetic_recording


def test_exact_on_noise_free_consistent_data():
    """Readings from cop_to_taxels at the true points, torques −Jᵀf: the likelihood's minimum
    is the truth, reached from the nominal rotations (offsets up to 30°)."""
    rec, Rt, kin = synthetic_recording("index_tip", T=200, idle=20)
    prob = prepare(rec, kinematics=kin)
    jr = refine_joint(prob, prob.array.rotations, 1.0, JointConfig(gains="none", tau_noise=1e-3, taxel_noise=1e-3))
    e = orientation_errors_deg(jr.rotations.numpy(), Rt)
    assert e.max() < 0.01, e.max()
    assert jr.rms_tau < 1e-5 and jr.rms_taxel < 1e-5


@pytest.mark.parametrize("gains", ["global", "taxel"])
def test_recovers_reading_gains(gains):
    rec, Rt, kin = synthetic_recording("index_middle", T=300, idle=40, tau_noise=0.002, taxel_noise=0.005, seed=3)
    g = torch.Generator().manual_seed(1)
    true = (torch.full((16,), 1.25) if gains == "global" else 0.8 + 0.4 * torch.rand(16, generator=g)).numpy()
    rec.taxel_forces = rec.taxel_forces * true[None, :, None]
    res = fit_orientations(prepare(rec, kinematics=kin), FitConfig(gains=gains))
    # correction gains multiply the readings: s_i = 1 / the taxel's sensitivity
    assert np.abs(res.taxel_gains * true - 1).max() < (0.01 if gains == "global" else 0.03)
    e = orientation_errors_deg(res.rotations, Rt)
    assert np.median(e) < 0.5 and np.percentile(e, 95) < 3.0, e
    # without the gains the rotations cannot absorb the scale: a worse torque fit
    res0 = fit_orientations(prepare(rec, kinematics=kin), FitConfig(gains="none"))
    assert res0.joint["chi2"] > res.joint["chi2"] + 0.05


def test_bad_config_and_unknown_noise():
    with pytest.raises(ValueError, match="gains"):
        FitConfig(gains="per-axis").validate()
    with pytest.raises(ValueError, match="taxel_noise"):
        JointConfig(taxel_noise=-1.0).validate()
    rec, Rt, kin = synthetic_recording("index_tip", T=60, idle=20)
    prob = prepare(rec, kinematics=kin)
    prob.counts["idle_taxel_std"] = None  # as with too few idle frames to measure it
    with pytest.raises(ValueError, match="noise levels are unknown"):
        refine_joint(prob, prob.array.rotations, 1.0, JointConfig())
    res = fit_orientations(prob, FitConfig(steps=5))  # the fit says it skipped the refinement
    assert any("skipped" in w for w in res.warnings())


def clean_drop(col, res):
    """Residual drop against the torques *before* the 2 mN·m noise was added (same frames,
    same tare): what the rotations explain, not hidden by the noise floor."""
    import dataclasses

    clean = prepare(dataclasses.replace(col.recording, tau=col.tau_clean))
    r0 = res.tau_hat_nominal - clean.tau.numpy()
    r1 = res.tau_hat - clean.tau.numpy()
    return float(np.sqrt((r0 ** 2).mean() / (r1 ** 2).mean()))


def _check(col, res, med=0.5, p95=3.0, drop=10.0):
    e = orientation_errors_deg(res.rotations, col.true_rotations)
    assert np.median(e) <= med and np.percentile(e, 95) <= p95, (np.median(e), np.percentile(e, 95))
    noise = res.counts["idle_tau_rms"]
    assert res.rms_after < 1.15 * noise, (res.rms_after, noise)  # at the noise floor
    assert clean_drop(col, res) >= drop, clean_drop(col, res)
    assert res.residual_drop > 1.5
    w = res.warnings()
    if w:  # the only warning allowed: a tare bound the data's own tare error explains (below)
        assert len(w) == 1 and "tare's common error was bounded" in w[0], w
        assert tare_error_z(col, res).max() >= 2.0, tare_error_z(col, res)
    assert abs(res.gain - 1.0) < 0.02
    return e


def tare_error_z(col, res):
    """The recording's actual tare error per joint in prior std (σ_τ/√n): the mean of the noise
    added to the idle frames the tare averages. The 3σ bound (JointConfig.tare_bound) is two-sided
    per component, 4 per tare group, so on correct data it fires on ≈ 1 % of groups, more with the
    estimate's own scatter; when it fires on collected data a true draw must be near it."""
    idle = np.setdiff1d(np.arange(len(col.recording.tau)), prepare(col.recording).rows)
    b = (col.recording.tau - col.tau_clean)[idle].mean(axis=0)
    return np.abs(b) / (res.counts["idle_tau_rms"] / math.sqrt(len(idle)))


@pytest.mark.parametrize("module", ["index_tip", "index_middle"])
def test_mujoco_cop_readings_short(module):
    """400 MuJoCo presses, readings by cop_to_taxels of MuJoCo's contact, 2 mN·m + 5 mN noise."""
    from copskin.calibration.collect import CollectConfig, collect

    col = collect(CollectConfig(module=module, samples=400, seed=2, response="cop"))
    res = fit_orientations(prepare(col.recording), FitConfig())
    _check(col, res)


@pytest.mark.slow
@pytest.mark.parametrize("module", ["index_tip", "index_middle"])
def test_mujoco_cop_readings_full_size(module):
    """The issue's check at full size: 2400 presses (measured: tip 0.13 / 0.20°, phalanx
    0.08 / 0.15°, docs/calibration.md)."""
    from copskin.calibration.collect import CollectConfig, collect

    col = collect(CollectConfig(module=module, samples=2400, seed=0, response="cop"))
    res = fit_orientations(prepare(col.recording), FitConfig())
    e = _check(col, res, med=0.3, p95=0.5)
    assert math.isfinite(float(e.max()))


def test_kernel_response_selects_the_parallel_model():
    """Elastic-layer kernel readings (each taxel a scaled copy of the load, not the CoP mapping's
    spread): the CoP model's χ² is far above 1, the parallel model's ≈ 1, and it is used."""
    rec, Rt, kin = synthetic_recording("index_tip", T=400, idle=60, response="kernel", tau_noise=0.002,
                                       taxel_noise=0.005)
    res = fit_orientations(prepare(rec, kinematics=kin), FitConfig())
    assert res.joint["model"] == "parallel" and res.joint["chi2_by_model"]["cop"] > 3.0
    assert res.joint["chi2"] < 1.2
    e = orientation_errors_deg(res.rotations, Rt)
    e0 = orientation_errors_deg(res.adam_rotations, Rt)
    assert np.median(e) < 1.5 and np.median(e) < 0.2 * np.median(e0), (np.median(e), np.median(e0))
    # the torque check (readings' direction, torques' magnitude) reproduces its own numbers, and the
    # fitted rotations explain the torques as well as the true ones
    assert res.rms_at(res.nominal_rotations) == pytest.approx(res.rms_nominal, rel=1e-9)
    assert res.rms_at(res.rotations) == pytest.approx(res.rms_after, rel=1e-9)
    assert res.rms_at(Rt) == pytest.approx(res.rms_after, rel=0.02) and res.rms_nominal > 1.5 * res.rms_after
    # at the noise floor of a check that fits one magnitude per frame (σ_τ √(3/4)), not below it
    floor = res.counts["idle_tau_rms"] * math.sqrt(0.75)
    assert res.floor_factor == pytest.approx(math.sqrt(0.75)) and 0.85 * floor < res.rms_after <= 1.05 * floor
    with pytest.raises(ValueError, match="rms_at rotations"):
        res.rms_at(Rt[:3])


def test_joint_result_not_used_when_no_model_explains_the_readings():
    """Boussinesq–Cerruti readings (shear loads taxels ahead and behind differently): neither the
    CoP mapping nor the parallel model explains them; the fit keeps the Adam rotations, says why.
    150 contact frames: measured χ² 54–60 (parallel) and 168–208 (CoP) over seeds 0–2, against
    the bound 1.5 (at 300 frames the test cost twice the CPU)."""
    rec, Rt, kin = synthetic_recording("index_tip", T=150, idle=40, response="boussinesq", tau_noise=0.002,
                                       taxel_noise=0.005)
    res = fit_orientations(prepare(rec, kinematics=kin), FitConfig())
    assert res.joint["chi2"] > 1.5 and "rejected" in res.joint
    assert set(res.joint["chi2_by_model"]) == {"cop", "parallel"}
    assert np.allclose(res.rotations, res.adam_rotations)
    assert any("not used" in w for w in res.warnings())
    with pytest.raises(ValueError, match="joint_chi2_max"):
        FitConfig(joint_chi2_max=0).validate()
    with pytest.raises(ValueError, match="joint_model"):
        FitConfig(joint_model="gaussian").validate()


@pytest.mark.parametrize("module", ["index_tip", "index_middle"])
def test_mujoco_elastic_readings_short(module):
    """400 MuJoCo presses, elastic-layer (kernel) readings: the parallel model is selected and
    takes the error from ≈ 20° (Adam) to about a degree or two (measured with the tare
    correction: tip 0.56 / 1.14°, phalanx 1.61 / 1.89°; without it 0.49 / 1.04° and 1.14 / 1.52°; the phalanx at
    one pose and 400 presses is noise-limited, ±0.5° between seeds; 2400 presses:
    docs/calibration.md)."""
    from copskin.calibration.collect import CollectConfig, collect

    col = collect(CollectConfig(module=module, samples=400, seed=2))
    res = fit_orientations(prepare(col.recording), FitConfig())
    assert res.joint["model"] == "parallel" and res.joint["chi2"] < 1.2
    e = orientation_errors_deg(res.rotations, col.true_rotations)
    assert np.median(e) < 2.0 and np.percentile(e, 95) < 3.0, (np.median(e), np.percentile(e, 95))


@pytest.mark.slow
@pytest.mark.parametrize("module, poses", [("index_tip", None), ("index_middle", "multi")])
def test_mujoco_elastic_readings_full_size(module, poses):
    """The issue's check: 2400 presses, kernel readings, 2 mN·m + 5 mN, median ≤ 0.5° and p95 ≤ 3°
    (measured, seed 0: tip at one pose 0.15 / 0.28°; phalanx at the three MULTI_POSES 0.22 /
    0.36°, at one pose 0.43 / 0.56°; docs/calibration.md)."""
    from copskin.calibration.collect import MULTI_POSES, CollectConfig, collect

    col = collect(CollectConfig(module=module, samples=2400, seed=0, poses=MULTI_POSES if poses else None))
    res = fit_orientations(prepare(col.recording), FitConfig())
    assert res.joint["model"] == "parallel"
    e = orientation_errors_deg(res.rotations, col.true_rotations)
    assert np.median(e) <= 0.5 and np.percentile(e, 95) <= 3.0, (np.median(e), np.percentile(e, 95))
