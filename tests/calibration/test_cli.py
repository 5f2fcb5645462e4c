import numpy as np
import yaml

from copskin.cli import main


def test_collect_fit_delay_cli(tmp_path, capsys):
    data = tmp_path / "d.h5"
    assert main(["calibrate", "collect", "--samples", "60", "--out", str(data), "--nthread", "1", "--seed", "1"]) == 0
    truth = tmp_path / "d.truth.yaml"
    assert truth.exists()
    out = tmp_path / "rot.yaml"
    # 60 presses, 10 Adam steps: no mapping explains the held-out torques (and 6 idle frames give
    # no noise floor): rejected, exit 3, the nominal rotations written with status 'rejected'
    assert main(["calibrate", "fit", str(data), "--out", str(out), "--truth", str(truth), "--steps", "10",
                 "--rounds", "1"]) == 3
    assert "calibration rejected" in capsys.readouterr().err
    d = yaml.safe_load(out.read_text())
    assert d["module"] == "index_tip" and d["status"] == "rejected" and np.asarray(d["rotations"]).shape == (30, 3, 3)
    from copskin.calibration.calibfile import apply_calibration
    from copskin.tactile.xela import allegro_right

    tip = allegro_right()["index_tip"]
    np.testing.assert_allclose(np.asarray(d["rotations"]), tip.rotations_np, atol=1e-12)
    import pytest

    with pytest.raises(ValueError, match="rejected"):
        apply_calibration(tip, out)
    assert apply_calibration(tip, out, allow_rejected=True).rotations_np.shape == (30, 3, 3)
    assert main(["calibrate", "delay", str(data)]) == 0
    assert "tactile delay" in capsys.readouterr().out


def test_cli_bad_input_is_a_clear_error(tmp_path, capsys):
    assert main(["calibrate", "fit", str(tmp_path / "missing.h5")]) == 2
    assert "no such file" in capsys.readouterr().err


def test_collect_cop_fit_export_cli(tmp_path, capsys, whole_hand):
    """--response cop (the paper's simulated readings) and the joint fit from the command line;
    then export of a whole-hand recording of the same data back to the calibration format."""
    data = tmp_path / "c.h5"
    assert main(["calibrate", "collect", "--module", "index_middle", "--samples", "200", "--response", "cop",
                 "--out", str(data), "--nthread", "1", "--seed", "2"]) == 0
    out = tmp_path / "rot.yaml"
    assert main(["calibrate", "fit", str(data), "--out", str(out), "--truth", str(tmp_path / "c.truth.yaml")]) == 0
    d = yaml.safe_load(out.read_text())
    assert d["errors_deg"]["fitted"]["median"] < 0.5 and d["errors_deg"]["fitted"]["p95"] < 3.0
    assert d["joint"]["chi2"] < 1.2 and len(d["taxel_gains"]) == 16 and not d["warnings"]
    assert d["status"] == "accepted" and d["validation"]["chosen"] == "configured"
    assert (tmp_path / "rot_loss.png").stat().st_size > 1000
    assert "reduced χ²" in capsys.readouterr().out

    from copskin.calibration.dataset import load_recording
    from copskin.tactile.xela import allegro_right

    rec = load_recording(data)
    whole_hand(tmp_path / "hw.h5", rec, allegro_right()["index_middle"].rotations_np)
    assert main(["calibrate", "export", str(tmp_path / "hw.h5"), "--finger", "index", "--module", "index_middle",
                 "--out", str(tmp_path / "x.h5")]) == 0
    back = load_recording(tmp_path / "x.h5")
    assert np.abs(back.taxel_forces - rec.taxel_forces).max() < 1e-6
    assert main(["calibrate", "export", str(tmp_path / "hw.h5"), "--finger", "thumb", "--module", "index_middle"]) == 2
    assert "sits on the index finger" in capsys.readouterr().err


def test_align_cli_recovers_sigma(tmp_path, capsys):
    """Paired data made by the mapping itself with σ = 0.6 pitch on two modules: align finds it."""
    import torch

    from copskin.hardware.protocol import Layout
    from copskin.hardware.recorder import Field, Recorder
    from copskin.tactile.cop import cop_to_taxels
    from copskin.tactile.xela import allegro_right

    layout, arrays = Layout.allegro_right(), allegro_right()
    g = torch.Generator().manual_seed(0)
    T = 150
    taxels, cf, cp = np.zeros((T, 368, 3)), np.zeros((T, 18, 3)), np.zeros((T, 18, 3))
    for m in ("index_tip", "index_middle"):
        a, k = arrays[m], layout.names.index(m)
        p = a.sample_surface(T, g)
        n = a.normals[a.positions.sub(p[:, None]).norm(dim=-1).argmin(-1)]
        f = -(0.3 + torch.rand(T, 1, generator=g, dtype=torch.float64)) * n  # pressing into the pad
        taxels[:, layout.slice(m)] = cop_to_taxels(f, p, a.positions, a.normals, 0.6 * a.pitch, a.pitch).numpy()
        cf[:, k], cp[:, k] = f.numpy(), p.numpy()
    fields = {"time": Field((), "float64", "s"), "taxels": Field((368, 3), "float32", "N", "sensor"),
              "cop_force": Field((18, 3), "float32", "N", "sensor"), "cop_point": Field((18, 3), "float32", "m", "sensor")}
    with Recorder(tmp_path / "p.h5", fields, flush_period=0.05) as w:
        for t in range(T):
            w.append(time=float(t), taxels=taxels[t], cop_force=cf[t], cop_point=cp[t])
    out = tmp_path / "al.yaml"
    assert main(["calibrate", "align", str(tmp_path / "p.h5"), "--out", str(out), "--steps", "150"]) == 0
    d = yaml.safe_load(out.read_text())
    assert set(d["modules"]) == {"index_tip", "index_middle"}
    for m, r in d["modules"].items():
        assert abs(r["sigma_per_pitch"] - 0.6) < 0.05, (m, r)
        assert r["force_rmse_N"][1] < r["force_rmse_N"][0]
    assert main(["calibrate", "align", str(tmp_path / "p.h5"), "--modules", "palm_9"]) == 2


def test_cli_mapping_choices_are_the_libraries_candidates():
    # the CLI keeps its own copy (it must not import torch to build --help): the two must agree
    from copskin.calibration.validation import CANDIDATES
    from copskin.cli.calibrate import CANDIDATES as CLI

    assert CLI == CANDIDATES
