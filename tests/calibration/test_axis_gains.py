"""Per-axis taxel gains from the calibration recording's readings (issue 18, the bring-up step
before the orientation fit; copskin/calibration/axis_gains.py, ``copskin calibrate gains``).

Data: synthetic presses on index_tip (400 contacts, 2 mN·m / 5 mN noise, hidden rotations up to
30°) read through the project's direction-keeping elastic layer (``kernel``), each taxel axis
scaled by U(0.8, 1.2) as a skin read with nominal gains; the gains are compared with the truth
normalised to a geometric mean of 1 per taxel (what the readings can give). Measured (seed 3):
relative gain error 9.41 % RMS at unit gains → 3.16 % fitted; held-out cross-direction residual
13.30 → 6.02 mN (noise 4.94). Without gain errors the gains are rejected (6.08 against 5.99 mN:
nothing to explain); on the full Boussinesq–Cerruti traction, which does not keep the load's
direction, rejected (34.1 mN, 6.9× the noise). With the true rotations held fixed (the second
round's use, with a torque fit's): 0.51 %, held-out 4.86 mN."""

import numpy as np
import pytest
import yaml

from copskin.calibration.axis_gains import axis_gains_heldout
from copskin.calibration.dataset import save_recording
from copskin.calibration.problem import prepare
from copskin.calibration.synthetic import synthetic_recording
from copskin.cli import main


def _gained(rec, spread=0.2, seed=7):
    D = np.random.default_rng(seed).uniform(1 - spread, 1 + spread, (rec.num_taxels, 3))
    out = rec.__class__(**{**rec.__dict__, "taxel_forces": rec.taxel_forces * D[None]})
    return out, D / np.exp(np.log(D).mean(1, keepdims=True))


@pytest.fixture(scope="module")
def kernel_tip():
    return synthetic_recording("index_tip", T=400, idle=60, response="kernel", tau_noise=0.002, taxel_noise=0.005,
                               seed=3)


def _rms_pct(g, truth):
    return float(np.sqrt(((100 * (g / truth - 1)) ** 2).mean()))


def test_gains_of_a_direction_keeping_skin_are_recovered(kernel_tip):
    rec, _, kin = kernel_tip
    r, Dn = _gained(rec)
    res = axis_gains_heldout(prepare(r, kinematics=kin))
    assert res.accepted, res.reason
    assert 8.0 < _rms_pct(np.ones_like(Dn), Dn) < 11.0  # what nominal gains leave
    assert _rms_pct(res.gains, Dn) < 4.5, _rms_pct(res.gains, Dn)
    assert np.allclose(np.log(res.gains).mean(1), 0.0, atol=1e-9)  # geometric mean 1 per taxel
    assert res.heldout_rms < 0.6 * res.heldout_rms_unit and res.heldout_rms < 1.5 * res.floor


def test_gains_with_the_rotations_held_fixed(kernel_tip):
    rec, Rt, kin = kernel_tip
    r, Dn = _gained(rec)
    prob = prepare(r, kinematics=kin)
    res = axis_gains_heldout(prob, rotations=Rt)
    assert res.accepted and _rms_pct(res.gains, Dn) < 1.0, _rms_pct(res.gains, Dn)
    np.testing.assert_array_equal(res.rotations, Rt)
    with pytest.raises(ValueError, match=r"rotations: expected shape \(30, 3, 3\)"):
        axis_gains_heldout(prob, rotations=Rt[:5])


def test_no_gain_error_and_a_skin_that_turns_the_load_are_rejected(kernel_tip):
    rec, _, kin = kernel_tip
    res = axis_gains_heldout(prepare(rec, kinematics=kin))
    assert not res.accepted and "do not explain unseen readings better" in res.reason, res.reason
    assert _rms_pct(res.gains, np.ones_like(res.gains)) < 4.5  # and what it found is small
    bous, _, kin_b = synthetic_recording("index_tip", T=400, idle=60, response="boussinesq", tau_noise=0.002,
                                         taxel_noise=0.005, seed=3)
    r, _ = _gained(bous)
    res = axis_gains_heldout(prepare(r, kinematics=kin_b))
    assert not res.accepted and ("reading noise" in res.reason or "outside" in res.reason), res.reason
    assert res.heldout_rms > 3 * res.floor


def test_cli_gains_writes_the_skin_with_the_gains_or_nothing(tmp_path, kernel_tip, capsys):
    from copskin.hardware.calibration import XelaCalibration

    rec, _, _ = kernel_tip
    cal = XelaCalibration.nominal_for()
    skin = tmp_path / "skin.yaml"
    cal.save(skin)
    r, Dn = _gained(rec)
    data = save_recording(r, tmp_path / "gained.h5")
    out = tmp_path / "skin_gains.yaml"
    truth = tmp_path / "truth.yaml"
    tg = cal.gain.copy()
    sl = cal.layout.slice("index_tip")
    tg[sl] = 700.0 * Dn  # a client on the true gains would read the unscaled forces
    XelaCalibration(**{**{k: getattr(cal, k) for k in cal.__dataclass_fields__}, "gain": tg}).save(truth)
    resc = tmp_path / "rescaled.h5"
    assert main(["calibrate", "gains", str(data), "--skin", str(skin), "--out", str(out), "--truth", str(truth),
                 "--rescaled", str(resc)]) == 0
    printed = " ".join(capsys.readouterr().out.split())  # rich wraps lines
    assert "error against --truth's relative gains" in printed and "unit gains 9.41 %" in printed
    new = XelaCalibration.load(out)
    g = new.gain[sl] / 700.0
    assert _rms_pct(g, Dn) < 4.5
    others = np.ones(cal.layout.num_taxels, bool)
    others[sl] = False
    np.testing.assert_array_equal(new.gain[others], cal.gain[others])
    np.testing.assert_array_equal(new.offset, cal.offset)
    from copskin.calibration.dataset import load_recording

    back = load_recording(resc)  # the readings the client on the new file would give: the unscaled ones × a taxel scale
    np.testing.assert_allclose(back.taxel_forces, r.taxel_forces / g[None], rtol=1e-12)
    np.testing.assert_allclose(back.tau, r.tau)
    # nothing to explain: exit 3, no file
    plain = save_recording(rec, tmp_path / "plain.h5")
    out2 = tmp_path / "skin_plain.yaml"
    assert main(["calibrate", "gains", str(plain), "--skin", str(skin), "--out", str(out2)]) == 3
    err = capsys.readouterr().err
    assert "gains rejected, no file written" in err and len(err.strip().splitlines()) == 1
    assert not out2.exists()
    assert main(["calibrate", "gains", str(plain), "--skin", str(tmp_path / "missing.yaml"), "--out", str(out2)]) == 2
    assert "--skin" in capsys.readouterr().err
    from copskin.calibration.calibfile import save_calibration
    from copskin.tactile.xela import allegro_right

    bad = save_calibration(tmp_path / "rej.yaml", "index_tip", allegro_right()["index_tip"].rotations_np,
                           extra={"status": "rejected"})
    assert main(["calibrate", "gains", str(data), "--skin", str(skin), "--rotations", str(bad), "--out", str(out2)]) == 2
    assert "--rotations" in capsys.readouterr().err and not out2.exists()
