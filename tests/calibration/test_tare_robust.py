"""A tare that cannot run away (issue 16, item 3), on readings of the independent half-space skin
(tests/calibration/halfspace.py): dead channels are errors naming them, weak contacts that the
readings miss do not count as idle, and the tare correction stays within its prior."""

import numpy as np
import pytest

from copskin.calibration.joint import JointConfig, refine_joint
from copskin.calibration.problem import prepare
from copskin.calibration.synthetic import synthetic_recording
from copskin.cli import main

from .halfspace import halfspace_recording


@pytest.fixture(scope="module")
def small():
    return halfspace_recording("index_middle", T=120, idle=40, seed=2)


def test_dead_torque_channel_is_an_error_naming_it(small):
    rec, _, kin = small
    dead = rec.__class__(**{**rec.__dict__, "tau": rec.tau.copy()})
    dead.tau[:, 3] = 0.0
    with pytest.raises(ValueError, match=r"torque channel tau\[:, 3\] \(index_3\).*dead"):
        prepare(dead, kinematics=kin)


def test_dead_taxel_is_an_error_naming_it(small):
    rec, _, kin = small
    dead = rec.__class__(**{**rec.__dict__, "taxel_forces": rec.taxel_forces.copy()})
    dead.taxel_forces[:, 7] = 0.0
    with pytest.raises(ValueError, match=r"taxel 7, axis x.*dead taxel"):
        prepare(dead, kinematics=kin)


def test_dead_channel_from_the_cli_exits_2(tmp_path, small, capsys):
    from copskin.calibration.dataset import save_recording

    rec, _, _ = small
    dead = rec.__class__(**{**rec.__dict__, "tau": rec.tau.copy()})
    dead.tau[:, 1] = 0.0
    path = save_recording(dead, tmp_path / "dead.h5")
    out = tmp_path / "rot.yaml"
    assert main(["calibrate", "fit", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "tau[:, 1] (index_1)" in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_weak_contacts_do_not_count_as_idle():
    """60 contacts of 0.05–0.5 N on an insensitive spot read as idle (< 0.05 N) but load the
    joints; with them in the tare the idle noise read 5–15 mN·m at 2 mN·m true noise."""
    rec, _, kin = halfspace_recording("index_middle", T=100, idle=120, weak=60, seed=3)
    prob = prepare(rec, kinematics=kin)
    assert 1.5e-3 < prob.counts["idle_tau_rms"] < 2.6e-3, prob.counts["idle_tau_rms"]
    assert prob.counts["idle_rejected_by_torque"] >= 40
    assert prob.counts["idle"] >= 110  # the true idle frames stay


def test_tare_correction_is_bounded_by_its_prior():
    """1000 idle frames say the tare is good to 0.06 mN·m; the contact frames carry a 4 mN·m
    drift (not a tare error the prior allows): the correction is clipped to 3 prior std and
    said so, instead of following the drift."""
    rec, Rt, kin = synthetic_recording("index_tip", T=300, idle=1000, response="kernel", tau_noise=0.002,
                                       taxel_noise=0.005, seed=6)
    rec.tau[:300] += 4e-3
    prob = prepare(rec, kinematics=kin)
    jr = refine_joint(prob, prob.array.rotations, 1.0, JointConfig(model="parallel", gains="none",
                                                                   point_prior_pitch=0.02, iterations=10))
    sb = jr.tau_noise / np.sqrt(prob.tare_frames[0])
    assert jr.tare_note.startswith("bounded"), jr.tare_note
    assert np.abs(jr.tare_offset).max() <= 3.0 * sb * (1 + 1e-9)
    assert np.abs(jr.tare_offset).max() > 2.9 * sb


def test_reading_offsets_are_tared_when_the_idle_frames_show_them():
    """5 mN offsets per taxel axis (5 mN noise) on the project's elastic layer: the fit went from
    0.3 to 25° median error; the idle frames show them, so the readings are tared (auto)."""
    from copskin.calibration.orientation import FitConfig, fit_orientations, orientation_errors_deg

    from .halfspace import corrupt

    rec0, Rt, kin = synthetic_recording("index_tip", T=300, idle=60, response="kernel", tau_noise=0.002,
                                        taxel_noise=0.005, seed=0)
    rec = corrupt(rec0, gain_err=0.0, crosstalk=0.0, offset=0.005, seed=0)
    prob = prepare(rec, kinematics=kin)
    assert prob.counts["reading_offset_z"] > 5 and 0.005 < prob.counts["reading_offset_max_N"] < 0.03
    e = orientation_errors_deg(fit_orientations(prob, FitConfig()).rotations, Rt)
    assert np.median(e) < 1.0 and np.percentile(e, 95) < 3.0, (np.median(e), np.percentile(e, 95))
    # without offsets nothing is subtracted
    clean = prepare(rec0, kinematics=kin)
    assert clean.counts["reading_offset_max_N"] is None and clean.counts["reading_offset_z"] < 5
