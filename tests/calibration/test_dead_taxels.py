"""Dead taxels a bring-up knows are left out of the fit, not fatal (issues 16 and 18):
``prepare(..., dead=)`` / ``calibrate fit --dead / --skin`` fit the live taxels and write the dead
ones nominal and flagged; a constant channel nobody declared dead stays an error naming it.

Data: the project's elastic layer (synthetic kernel presses, 200 contacts, 2 mN·m torque and
5 mN reading noise, hidden rotations up to 30°), taxels 4 and 14 of index_tip zeroed in every
frame as the client reads a masked taxel (middle_tip's dead taxels on real.yaml). Measured,
seeds 1–3, median error of the live taxels, all alive → 4 and 14 declared dead: 0.504 → 0.505,
0.608 → 0.644, 0.618 → 0.621° (max 1.17 → 1.21, 1.55 → 1.47, 1.35 → 1.34°)."""

import numpy as np
import pytest
import yaml

from copskin.calibration.dataset import save_recording
from copskin.calibration.dead import check_dead, expand_result, live_array, parse_dead
from copskin.calibration.orientation import FitConfig, orientation_errors_deg
from copskin.calibration.problem import prepare
from copskin.calibration.synthetic import synthetic_recording
from copskin.calibration.validation import select_and_fit
from copskin.cli import main
from copskin.tactile.xela import allegro_right

DEAD = (4, 14)


def _zeroed(rec, dead=DEAD):
    r = rec.__class__(**{**rec.__dict__, "taxel_forces": rec.taxel_forces.copy()})
    r.taxel_forces[:, list(dead)] = 0.0
    return r


@pytest.fixture(scope="module")
def kernel_tip():
    return synthetic_recording("index_tip", T=200, idle=40, response="kernel", tau_noise=0.002, taxel_noise=0.005,
                               seed=1)


def _fit(prob):
    sel = select_and_fit(prob, FitConfig(), names=("configured",), folds=3)
    assert sel.accepted
    res = sel.result
    res.angle_std_deg = sel.angle_std_deg
    return expand_result(res, prob)


def test_declared_dead_taxels_fit_the_others_as_well_as_alive(kernel_tip):
    rec, Rt, kin = kernel_tip
    live = np.array([i for i in range(rec.num_taxels) if i not in DEAD])
    alive = _fit(prepare(rec, kinematics=kin))
    prob = prepare(_zeroed(rec), kinematics=kin, dead=DEAD)
    assert prob.array.num_taxels == rec.num_taxels - 2 and list(prob.dead) == list(DEAD)
    assert prob.counts["dead_taxels"] == list(DEAD)
    masked = _fit(prob)
    e_alive = orientation_errors_deg(alive.rotations, Rt)[live]
    e_dead = orientation_errors_deg(masked.rotations, Rt)[live]
    e_nom = orientation_errors_deg(prob.nominal_module_rotations, Rt)
    assert np.median(e_nom[live]) > 10.0  # hidden rotations up to 30°: the fit has something to find
    assert np.median(e_alive) < 0.8 and np.median(e_dead) < 0.8, (np.median(e_alive), np.median(e_dead))
    assert abs(np.median(e_dead) - np.median(e_alive)) < 0.15, (np.median(e_alive), np.median(e_dead))
    assert e_dead.max() < 2.0
    # the dead taxels: nominal, flagged, nothing known
    nominal = allegro_right()["index_tip"].rotations_np
    np.testing.assert_array_equal(masked.rotations[list(DEAD)], nominal[list(DEAD)])
    assert set(DEAD) <= set(masked.flagged)
    assert np.isinf(masked.angle_std_deg[list(DEAD)]).all() and np.isfinite(masked.angle_std_deg[live]).all()
    assert (masked.active_samples[list(DEAD)] == 0).all() and (masked.active_samples[live] > 0).any()
    # rms_at takes whole-module rotations; the dead ones do not enter
    R = Rt.copy()
    R[list(DEAD)] = np.eye(3)
    assert masked.rms_at(R) == pytest.approx(masked.rms_at(Rt), rel=1e-12)


def test_undeclared_dead_taxel_stays_an_error_naming_it(kernel_tip):
    rec, _, kin = kernel_tip
    with pytest.raises(ValueError, match=r"taxel 4, axis x.*dead taxel.*--dead 4"):
        prepare(_zeroed(rec), kinematics=kin)
    with pytest.raises(ValueError, match=r"taxel 14, axis x.*dead taxel"):  # 4 declared, 14 not
        prepare(_zeroed(rec), kinematics=kin, dead=(4,))


def test_bad_dead_lists_name_the_argument():
    with pytest.raises(ValueError, match="dead: taxel 30 is outside index_tip's 0..29"):
        check_dead([30], 30, "index_tip")
    with pytest.raises(ValueError, match="dead: taxel 3 is listed twice"):
        check_dead([3, 3], 30)
    with pytest.raises(ValueError, match="all 2 taxels"):
        check_dead([0, 1], 2)
    with pytest.raises(ValueError, match="comma-separated"):
        parse_dead("4;14")
    assert parse_dead(" 14,4 ") == (14, 4) and check_dead((14, 4), 30) == (4, 14)


def test_live_array_keeps_the_module_surface():
    tip = allegro_right()["middle_tip"]
    sub = live_array(tip, DEAD)
    live = [i for i in range(tip.num_taxels) if i not in DEAD]
    assert sub.num_taxels == tip.num_taxels - 2 and sub.pitch == tip.pitch
    np.testing.assert_array_equal(sub.positions_np, tip.positions_np[live])
    np.testing.assert_array_equal(sub.shape_operators.numpy(), tip.shape_operators.numpy()[live])
    for k, i in enumerate(live):  # neighbours re-indexed among the live taxels
        assert [live[j] for j in sub.neighbors[k]] == [j for j in tip.neighbors[i] if j not in DEAD]


def test_cli_fit_with_dead_and_skin(tmp_path, kernel_tip, capsys):
    """``--dead`` and ``--skin`` (hw check's file, its masked taxels) declare them; without either
    the fit refuses the recording (exit 2, naming the channel)."""
    from copskin.hardware.calibration import XelaCalibration

    rec, Rt, _ = kernel_tip
    data = save_recording(_zeroed(rec), tmp_path / "dead.h5")
    out = tmp_path / "rot.yaml"
    assert main(["calibrate", "fit", str(data), "--out", str(out), "--mapping", "configured", "--folds", "3"]) == 2
    err = capsys.readouterr().err
    assert "taxel 4, axis x" in err and not out.exists()
    assert main(["calibrate", "fit", str(data), "--out", str(out), "--dead", "4,40"]) == 2
    assert "--dead 4,40" in capsys.readouterr().err
    cal = XelaCalibration.nominal_for()
    mask = cal.masked.copy()
    sl = cal.layout.slice("index_tip")
    mask[np.arange(sl.start, sl.stop)[list(DEAD)]] = True
    mask[cal.layout.slice("middle_tip").start] = True  # another module's dead taxel: not this recording's
    skin = tmp_path / "skin.yaml"
    cal.__class__(**{**{k: getattr(cal, k) for k in cal.__dataclass_fields__}, "masked": mask}).save(skin)
    truth = tmp_path / "truth.yaml"
    from copskin.calibration.calibfile import save_calibration

    save_calibration(truth, "index_tip", Rt)
    assert main(["calibrate", "fit", str(data), "--out", str(out), "--mapping", "configured", "--folds", "3",
                 "--skin", str(skin), "--truth", str(truth)]) == 0
    printed = capsys.readouterr().out
    assert "dead taxels 4, 14 of index_tip" in printed
    d = yaml.safe_load(out.read_text())
    assert d["status"] == "accepted" and d["dead_taxels"] == [4, 14] and {4, 14} <= set(d["flagged"])
    R = np.asarray(d["rotations"])
    assert R.shape == (30, 3, 3)
    np.testing.assert_allclose(R[list(DEAD)], allegro_right()["index_tip"].rotations_np[list(DEAD)], atol=1e-12)
    assert d["errors_deg"]["fitted_live"]["median"] < 0.8
    assert d["confidence"][4]["active_samples"] == 0 and d["confidence"][4]["flagged"]
