import numpy as np
import yaml

from copskin.cli import main


def test_collect_fit_delay_cli(tmp_path, capsys):
    data = tmp_path / "d.h5"
    assert main(["calibrate", "collect", "--samples", "60", "--out", str(data), "--nthread", "1", "--seed", "1"]) == 0
    truth = tmp_path / "d.truth.yaml"
    assert truth.exists()
    out = tmp_path / "rot.yaml"
    assert main(["calibrate", "fit", str(data), "--out", str(out), "--truth", str(truth), "--steps", "10",
                 "--rounds", "1"]) == 0
    d = yaml.safe_load(out.read_text())
    assert d["module"] == "index_tip" and np.asarray(d["rotations"]).shape == (30, 3, 3)
    assert len(d["confidence"]) == 30 and d["residual_Nm"]["rms_after"] < d["residual_Nm"]["rms_nominal"]
    assert (tmp_path / "rot_loss.png").stat().st_size > 1000
    assert main(["calibrate", "delay", str(data)]) == 0
    assert "tactile delay" in capsys.readouterr().out
