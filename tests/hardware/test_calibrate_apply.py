"""``copskin calibrate apply SKIN ROTATIONS... --out FILE``: calibrate fit's per-module rotations
into the client's calibration file (hw check's), the file ``--world-calibration`` and deploy read."""

import numpy as np
import pytest

from copskin.calibration.calibfile import save_calibration
from copskin.cli import main
from copskin.hardware.calibration import XelaCalibration
from copskin.hardware.world import WorldSkin
from copskin.hardware.world_config import WorldConfig, default_world_path

TIPS = ("index_tip", "middle_tip", "ring_tip", "thumb_tip")


@pytest.fixture(scope="module")
def truth():
    """The emulated real world's true skin calibration (gains, offsets, 8° rotations, dead taxels)."""
    return WorldSkin.true_calibration(WorldConfig.load(default_world_path()))


def _skin_file(path, truth):
    """A bring-up file as hw check writes it: the world's offsets and dead taxels, nominal gains
    and rotations (here also a temperature reference, which apply must keep)."""
    nom = XelaCalibration.nominal_for(truth.layout)
    from dataclasses import replace

    cal = replace(nom, offset=truth.offset.copy(), masked=truth.masked.copy(), temp_ref=np.full(len(truth.masked), 301.5))
    cal.save(path)
    return cal


def _rot_files(tmp_path, truth, modules=TIPS, status="accepted"):
    out = []
    for m in modules:
        p = tmp_path / f"{m}_rot.yaml"
        save_calibration(p, m, truth.rotations[truth.layout.slice(m)], extra={"status": status,
                         **({"rejected": "configured: held-out torque RMS 3.8x the noise floor"} if status == "rejected" else {})})
        out.append(str(p))
    return out


def test_apply_puts_each_modules_rotations_in_and_keeps_the_rest(tmp_path, truth, capsys):
    skin = _skin_file(tmp_path / "skin.yaml", truth)
    out = tmp_path / "skin_rot.yaml"
    assert main(["calibrate", "apply", str(tmp_path / "skin.yaml"), *_rot_files(tmp_path, truth, TIPS[:2]),
                 "--out", str(out)]) == 0
    got = XelaCalibration.load(out)
    lay = got.layout
    for m in lay.names:
        sl = lay.slice(m)
        want = truth.rotations[sl] if m in TIPS[:2] else skin.rotations[sl]
        np.testing.assert_allclose(got.rotations[sl], want, atol=1e-12, err_msg=m)
    assert not np.allclose(truth.rotations[lay.slice("index_tip")], skin.rotations[lay.slice("index_tip")], atol=1e-3)
    for k in ("offset", "gain", "sign", "masked", "temp_ref", "temp_coeff"):
        np.testing.assert_array_equal(getattr(got, k), getattr(skin, k), err_msg=k)
    assert got.nominal and got.masked.sum() == truth.masked.sum() > 0
    text = capsys.readouterr().out
    assert "index_tip: rotations from" in text and "(status accepted)" in text and "8.00° median" in text  # the world turns every taxel by 8°


def test_applied_true_rotations_decode_the_worlds_counts_to_its_forces(tmp_path, truth):
    """The convention check: counts the world's true skin makes for known sensor-frame forces,
    decoded with the true gains and the rotations put in by apply, give those forces back on the
    applied modules; with the nominal rotations they are 8° off."""
    norot = truth.with_rotations(XelaCalibration.nominal_for(truth.layout).rotations)
    norot.save(tmp_path / "norot.yaml")
    out = tmp_path / "applied.yaml"
    assert main(["calibrate", "apply", str(tmp_path / "norot.yaml"), *_rot_files(tmp_path, truth), "--out",
                 str(out)]) == 0
    applied = XelaCalibration.load(out)
    rng = np.random.default_rng(0)
    f_s = rng.normal(0, 1.0, (truth.layout.num_taxels, 3))
    counts = truth.forces_to_counts(f_s)
    for cal, ok in ((applied, True), (norot, False)):
        dec = cal.taxel_to_sensor(cal.counts_to_taxel_forces(counts))
        for m in TIPS:
            sl = truth.layout.slice(m)
            err = np.abs(dec[sl] - f_s[sl]).max()
            assert (err < 1e-9) if ok else (err > 0.05), (m, ok, err)


def test_rejected_and_bad_rotation_files_are_refused_by_name(tmp_path, truth, capsys):
    _skin_file(tmp_path / "skin.yaml", truth)
    skin, out = str(tmp_path / "skin.yaml"), str(tmp_path / "o.yaml")
    rej = _rot_files(tmp_path, truth, ("ring_tip",), status="rejected")
    assert main(["calibrate", "apply", skin, *rej, "--out", out]) == 2
    err = capsys.readouterr().err
    assert "ROTATIONS" in err and "rejected" in err and "--allow-rejected" in err and "3.8x" in err
    assert not (tmp_path / "o.yaml").exists()
    assert main(["calibrate", "apply", skin, *rej, "--out", out, "--allow-rejected"]) == 0
    np.testing.assert_allclose(XelaCalibration.load(out).rotations[truth.layout.slice("ring_tip")],
                               truth.rotations[truth.layout.slice("ring_tip")], atol=1e-12)
    good = _rot_files(tmp_path, truth, ("index_tip",))
    assert main(["calibrate", "apply", skin, good[0], good[0], "--out", out]) == 2
    assert "already given" in capsys.readouterr().err
    save_calibration(tmp_path / "short.yaml", "index_tip", truth.rotations[:16])  # index_tip has 30 taxels
    assert main(["calibrate", "apply", skin, str(tmp_path / "short.yaml"), "--out", out]) == 2
    assert "16 rotations" in capsys.readouterr().err
    save_calibration(tmp_path / "palm.yaml", "palm_9", truth.rotations[:24])
    assert main(["calibrate", "apply", skin, str(tmp_path / "palm.yaml"), "--out", out]) == 2
    assert "'palm_9'" in capsys.readouterr().err
    bent = truth.rotations[truth.layout.slice("index_tip")].copy()
    bent[3] *= 1.1  # not a rotation
    save_calibration(tmp_path / "bent.yaml", "index_tip", bent)
    assert main(["calibrate", "apply", skin, str(tmp_path / "bent.yaml"), "--out", out]) == 2
    assert "not proper rotations" in capsys.readouterr().err
    # the two kinds of file swapped: each named by its argument
    assert main(["calibrate", "apply", good[0], skin, "--out", out]) == 2
    assert "SKIN" in capsys.readouterr().err
    assert main(["calibrate", "apply", skin, skin, "--out", out]) == 2
    assert "ROTATIONS" in capsys.readouterr().err
    assert main(["calibrate", "apply", skin, str(tmp_path / "missing.yaml"), "--out", out]) == 2
    assert "no such file" in capsys.readouterr().err
