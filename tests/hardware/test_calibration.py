"""Counts → newtons, the calibration file, and the emulator's taxel response model."""

import numpy as np
import pytest
import torch
import yaml

from copskin.hardware.calibration import FORMAT, NOMINAL_GAIN, XelaCalibration
from copskin.hardware.sources import ScriptedPresses, TaxelResponse, perturbed_rotations
from copskin.tactile import xela
from copskin.tactile.cop import CoPModel
from copskin.tactile.rotations import geodesic_angle


def test_nominal_values_and_analytic_press(layout):
    cal = XelaCalibration.nominal_for(layout)
    assert cal.nominal and np.all(cal.offset == 32768) and np.all(cal.gain == 700.0)
    assert tuple(cal.sign[0]) == (1.0, 1.0, -1.0)
    # a flat patch taxel (R = I): 700 counts above idle on z is a 1 N press along the inward
    # normal (0, 0, -1): f_T = f_S = (0, 0, -1) N
    counts = np.full((368, 3), 32768.0)
    i = layout.slice("index_middle").start
    counts[i, 2] += 700
    f_s = cal.taxel_to_sensor(cal.counts_to_taxel_forces(counts))
    np.testing.assert_allclose(f_s[i], [0, 0, -1], atol=1e-12)
    assert np.abs(np.delete(f_s, i, 0)).max() == 0
    n = xela.allegro_right()["index_middle"].normals_np[0]
    assert float(f_s[i] @ n) == pytest.approx(1.0)  # a press: f·n > 0


def test_forces_to_counts_inverts_counts_to_forces(skin):
    truth = skin.truth
    f = np.random.default_rng(0).normal(size=(368, 3))
    back = truth.taxel_to_sensor(truth.counts_to_taxel_forces(truth.forces_to_counts(f)))
    np.testing.assert_allclose(back, f, atol=1e-12)


def test_yaml_round_trip_and_broadcasting(tmp_path, skin, layout):
    p = tmp_path / "cal.yaml"
    skin.truth.save(p)
    assert not list(tmp_path.glob("*.tmp"))  # atomic write leaves no temp file
    back = XelaCalibration.load(p)
    for k in ("offset", "gain", "sign", "rotations"):
        np.testing.assert_array_equal(getattr(back, k), getattr(skin.truth, k))
    assert back.nominal is False
    # per-axis and scalar values broadcast; unlisted modules take the defaults
    d = {"format": FORMAT, "nominal": False, "defaults": {"gain": [500, 600, 800]},
         "modules": {"index_tip": {"gain": 650, "sign": [1, -1, -1], "offset": [30000, 31000, 32000]}}}
    c = XelaCalibration.from_dict(d)
    tip = layout.slice("index_tip")
    assert np.all(c.gain[tip] == 650) and np.all(c.gain[layout.slice("palm_1")] == [500, 600, 800])
    assert np.all(c.sign[tip] == [1, -1, -1]) and np.all(c.offset[tip] == [30000, 31000, 32000])


@pytest.mark.parametrize("bad, match", [
    ({"modules": {"index_tip": {"gain": [1, 2]}}}, "index_tip.gain"),
    ({"modules": {"index_tip": {"gain": -700}}}, "gain"),
    ({"modules": {"index_tip": {"sign": [1, 0, 1]}}}, "sign"),
    ({"modules": {"pinky_tip": {}}}, "pinky_tip"),
    ({"modules": {"palm_1": {"rotations": [[[2, 0, 0], [0, 1, 0], [0, 0, 1]]] * 24}}}, "rotations"),
])
def test_bad_calibration_named(bad, match):
    with pytest.raises(ValueError, match=match):
        XelaCalibration.from_dict({"format": FORMAT, **bad})
    with pytest.raises(ValueError, match="format"):
        XelaCalibration.from_dict({"modules": {}})


def test_calibration_file_error_names_the_file(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text(yaml.safe_dump({"format": FORMAT, "modules": {"index_tip": {"gain": 0}}}))
    with pytest.raises(ValueError, match="bad.yaml"):
        XelaCalibration.load(p)


def test_perturbed_rotations_turn_by_the_angle():
    rng = np.random.default_rng(0)
    r0 = XelaCalibration.nominal_for().rotations
    r1 = perturbed_rotations(r0, 8.0, rng)
    ang = geodesic_angle(torch.from_numpy(r0), torch.from_numpy(r1)).numpy()
    np.testing.assert_allclose(np.degrees(ang), 8.0, atol=1e-6)
    np.testing.assert_allclose(np.linalg.det(r1), 1.0, atol=1e-12)


def test_response_model_dead_masked_noise(layout):
    dead = np.zeros(368, bool)
    masked = np.zeros(368, bool)
    tip = layout.slice("index_tip")
    dead[tip.start], masked[tip.start + 1] = True, True
    truth = XelaCalibration.nominal_for(layout)
    resp = TaxelResponse(truth, noise=0.0, dead=dead, masked=masked, dead_value=123)
    f = np.zeros((368, 3))
    f[tip] = [0.0, 0.0, 1.0]
    c, cal = resp.counts(f)
    assert cal is None and c.dtype == np.uint16
    assert np.all(c[tip.start] == 123)                    # dead: stuck
    assert np.all(c[tip.start + 1] == 32768)              # masked: idle whatever the force
    f_t = truth.counts_to_taxel_forces(c)
    expect = np.einsum("nji,nj->ni", truth.rotations[tip], f[tip])
    np.testing.assert_allclose(f_t[tip][2:], expect[2:], atol=0.5 / NOMINAL_GAIN[0])
    noisy = TaxelResponse(truth, noise=3.5, seed=1)
    z = np.stack([noisy.counts(np.zeros((368, 3)))[0] for _ in range(20)]).astype(float) - 32768
    assert abs(z.std() - 3.5) < 0.15 and abs(z.mean()) < 0.1
    assert np.all(np.clip(TaxelResponse(truth).counts(np.full((368, 3), 1e3))[0], 0, 65535) <= 65535)


def test_scripted_presses_are_cop_model_presses(layout):
    src = ScriptedPresses(rate=100.0, period=2.0, peak=1.5)
    f = src.forces(50, 0.0)  # τ = 0.5 s: a quarter period, F = 0.75 N for the first module
    force, point = src.press("index_tip", 50)
    arr = xela.allegro_right()["index_tip"]
    np.testing.assert_allclose(f[layout.slice("index_tip")],
                               CoPModel(arr).cop_to_taxels(force, point).detach().numpy())
    assert float(force.norm()) == pytest.approx(0.75 * np.sqrt(1 + 0.2 ** 2))
    assert np.all(f[layout.slice("palm_1")] == 0)
    with pytest.raises(ValueError, match="modules"):
        ScriptedPresses(modules=("pinky_tip",))
