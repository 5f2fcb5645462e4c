"""Whole-hand hardware recording (copskin.hardware.recorder) → one module's calibration
recording: rows, joints and the undone sensor rotations."""

import numpy as np
import pytest
import torch

from copskin.calibration.export import export_whole_hand
from copskin.calibration.synthetic import synthetic_recording


def test_export_undoes_the_recording_rotations(tmp_path, whole_hand):
    from copskin.calibration.calibfile import save_calibration
    from copskin.calibration.orientation import FitConfig, fit_orientations, orientation_errors_deg
    from copskin.calibration.problem import prepare
    from copskin.tactile.rotations import random_rotation
    from copskin.tactile.xela import allegro_right

    rec, Rt, kin = synthetic_recording("index_middle", T=300, idle=40, tau_noise=0.002, taxel_noise=0.005)
    nominal = allegro_right()["index_middle"].rotations_np
    whole_hand(tmp_path / "hw.h5", rec, nominal)
    out = export_whole_hand(tmp_path / "hw.h5", "index", "index_middle")
    assert out.taxel_forces.shape == rec.taxel_forces.shape
    assert np.abs(out.taxel_forces - rec.taxel_forces).max() < 1e-6  # float32 log
    assert np.abs(out.q - rec.q).max() < 1e-6 and np.abs(out.tau - rec.tau).max() < 1e-6
    assert np.all(np.diff(out.time) >= 0)
    # recorded with other (e.g. previously calibrated) rotations: the file says which
    other = (random_rotation((16,), 0.3, torch.Generator().manual_seed(4)).numpy() @ nominal)
    whole_hand(tmp_path / "hw2.h5", rec, other)
    save_calibration(tmp_path / "used.yaml", "index_middle", other)
    out2 = export_whole_hand(tmp_path / "hw2.h5", "index", "index_middle", rotations=tmp_path / "used.yaml")
    assert np.abs(out2.taxel_forces - rec.taxel_forces).max() < 1e-6
    wrong = export_whole_hand(tmp_path / "hw2.h5", "index", "index_middle")  # nominal assumed: not the same
    assert np.abs(wrong.taxel_forces - rec.taxel_forces).max() > 1e-3
    # and the exported recording calibrates like the original
    res = fit_orientations(prepare(out2, kinematics=kin), FitConfig())
    e = orientation_errors_deg(res.rotations, Rt)
    assert np.median(e) < 0.5, np.median(e)


def test_export_bad_input(tmp_path, whole_hand):
    rec, _, _ = synthetic_recording("index_middle", T=30, idle=5)
    from copskin.tactile.xela import allegro_right

    whole_hand(tmp_path / "hw.h5", rec, allegro_right()["index_middle"].rotations_np)
    with pytest.raises(ValueError, match="sits on the index finger"):
        export_whole_hand(tmp_path / "hw.h5", "middle", "index_middle")
    with pytest.raises(ValueError, match="rotations"):
        export_whole_hand(tmp_path / "hw.h5", "index", "index_middle", rotations=np.eye(3)[None].repeat(15, 0))
    import h5py

    with h5py.File(tmp_path / "hw.h5", "a") as f:
        f["taxels"].attrs["frame"] = "taxel"
    with pytest.raises(ValueError, match="'taxels' frame"):
        export_whole_hand(tmp_path / "hw.h5", "index", "index_middle")
    with pytest.raises(ValueError, match="no recording"):
        export_whole_hand(tmp_path / "missing.h5", "index", "index_middle")
