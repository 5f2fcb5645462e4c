import h5py
import numpy as np
import pytest

from copskin.calibration.dataset import CalibrationRecording, load_recording, save_recording


def _rec(T=12, N=30):
    rng = np.random.default_rng(0)
    return CalibrationRecording(q=np.tile([0.0, 0.3, 0.3, 0.3], (T, 1)), tau=0.01 * rng.standard_normal((T, 4)),
                                taxel_forces=0.1 * rng.standard_normal((T, N, 3)), time=np.arange(T) * 0.05,
                                module="index_tip", finger="index")


def test_round_trip(tmp_path):
    rec = _rec()
    p = save_recording(rec, tmp_path / "d.h5")
    back = load_recording(p)
    np.testing.assert_array_equal(back.taxel_forces, rec.taxel_forces)
    np.testing.assert_array_equal(back.tau, rec.tau)
    assert back.module == "index_tip" and back.finger == "index" and back.side == "right"
    with h5py.File(p) as fh:
        assert list(fh.attrs["joint_names"]) == ["index_0", "index_1", "index_2", "index_3"]
        assert fh["taxel_forces"].attrs["frame"] == "taxel"


def _edit(path, fn):
    with h5py.File(path, "r+") as fh:
        fn(fh)


@pytest.mark.parametrize("edit, message", [
    (lambda fh: (fh.__delitem__("tau"), fh.create_dataset("tau", data=np.zeros((12, 3)))), r"'tau' has shape \(12, 3\), expected \(T, 4\)"),
    (lambda fh: (fh.__delitem__("taxel_forces"), fh.create_dataset("taxel_forces", data=np.zeros((12, 16, 3))).attrs.__setitem__("frame", "taxel")),
     r"'taxel_forces' has shape \(12, 16, 3\), expected \(T, 30, 3\) \(30 taxels of module index_tip\)"),
    (lambda fh: fh["q"].__setitem__((3, 1), np.nan), r"'q' contains 1 NaN/Inf values \(first in rows \[3\]\)"),
    (lambda fh: fh["q"].attrs.__setitem__("units", "deg"), r"'q' has units 'deg', expected 'rad'"),
    (lambda fh: fh["q"].__setitem__((0, 1), 45.0), r"'q' reaches \|45\|, implausible in rad"),
    (lambda fh: fh.__delitem__("time"), r"missing dataset 'time'"),
    (lambda fh: fh["taxel_forces"].attrs.__setitem__("frame", "sensor"), r"in the 'sensor' frame"),
    (lambda fh: fh.attrs.__setitem__("joint_names", ["middle_0", "middle_1", "middle_2", "middle_3"]), r"joint_names"),
    (lambda fh: fh.attrs.__setitem__("module", "palm_1"), r"palm_1.*not on a finger"),
    (lambda fh: fh["time"].__setitem__(5, 0.0), r"'time' decreases at row 5"),
    (lambda fh: fh["tau"].__setitem__(slice(0, 2), np.zeros((2, 4))) or fh.__delitem__("q") or fh.create_dataset("q", data=np.zeros((11, 4))),
     r"'tau' has 12 rows but 'q' has 11"),
])
def test_loader_names_the_problem(tmp_path, edit, message):
    p = save_recording(_rec(), tmp_path / "d.h5")
    _edit(p, edit)
    with pytest.raises(ValueError, match=message):
        load_recording(p)


def test_taxels_alias_and_not_hdf5(tmp_path):
    p = save_recording(_rec(), tmp_path / "d.h5")
    _edit(p, lambda fh: fh.move("taxel_forces", "taxels"))
    assert load_recording(p).taxel_forces.shape == (12, 30, 3)
    bad = tmp_path / "x.h5"
    bad.write_text("not hdf5")
    with pytest.raises(ValueError, match="not a readable HDF5 file"):
        load_recording(bad)
