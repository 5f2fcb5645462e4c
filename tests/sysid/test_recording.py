import h5py
import numpy as np
import pytest

from copskin.robot.hand_data import JOINT_NAMES
from copskin.sysid.recording import read_recording, write_plan, write_recording


def test_plan_and_recording_round_trip(tmp_path, short_plan, noisy_recording):
    write_plan(tmp_path / "plan.h5", short_plan)
    plan = read_recording(tmp_path / "plan.h5", require_q=False)
    assert plan.q is None and np.array_equal(plan.q_target, short_plan.q_target)
    assert plan.segments == short_plan.segments and plan.probe_config == short_plan.config
    assert (plan.kp, plan.kv) == (3.0, 0.1)
    with pytest.raises(ValueError, match="missing dataset"):
        read_recording(tmp_path / "plan.h5")
    write_recording(tmp_path / "rec.h5", noisy_recording)
    rec = read_recording(tmp_path / "rec.h5")
    assert np.array_equal(rec.q, noisy_recording.q) and np.array_equal(rec.time, noisy_recording.time)


def _hw_like(path, rec, names=JOINT_NAMES, t_offset=1.7e9, extra_row=True, mutate=None):
    """A file as the hardware recorder writes it: SWMR layout, float32, Unix time, extra
    datasets, ``q`` one row longer than the others (killed mid-flush)."""
    import yaml

    time, qt, q = rec.time + t_offset, rec.q_target.astype(np.float32), rec.q.astype(np.float32)
    if mutate:
        time, qt, q = mutate(time.copy(), qt.copy(), q.copy())
    order = [JOINT_NAMES.index(n) for n in names]
    with h5py.File(path, "w", libver="latest") as f:
        f.attrs["schema"] = "copskin.recording/1"
        f.attrs["joint_names"] = list(names)
        f.attrs["kp"], f.attrs["kv"] = rec.kp, rec.kv
        f.attrs["plan_start"] = t_offset
        f.attrs["probe_segments"] = yaml.safe_dump([s.to_dict() for s in rec.segments])
        f.create_dataset("time", data=time)
        f.create_dataset("q_target", data=qt[:, order])
        f.create_dataset("q", data=np.concatenate([q[:, order], q[-1:, order]]) if extra_row else q[:, order])
        f.create_dataset("tau", data=np.zeros((len(time), 16), np.float32))


def test_reads_hardware_layout_and_reorders_joints(tmp_path, noisy_recording):
    perm = list(reversed(JOINT_NAMES))
    _hw_like(tmp_path / "hw.h5", noisy_recording, names=perm)
    rec = read_recording(tmp_path / "hw.h5")
    assert len(rec.time) == len(noisy_recording.time)
    assert np.allclose(rec.time, noisy_recording.time, atol=1e-6)
    assert np.allclose(rec.q, noisy_recording.q, atol=1e-6)  # float32, back in canonical order


@pytest.mark.parametrize("mutate, match", [
    (lambda t, qt, q: (t, qt, np.where(np.arange(len(q))[:, None] == 100, np.nan, q)), "q: non-finite.*row 100"),
    (lambda t, qt, q: (t, np.where(np.arange(len(qt))[:, None] == 7, np.inf, qt), q), "q_target: non-finite.*row 7"),
    (lambda t, qt, q: (np.where(np.arange(len(t)) == 50, t[49] - 0.001, t), qt, q), "strictly increasing.*row 50"),
    (lambda t, qt, q: (t + 0.5 * (np.arange(len(t)) >= 300), qt, q), "gap of 0.50"),
])
def test_bad_recordings_raise(tmp_path, noisy_recording, mutate, match):
    _hw_like(tmp_path / "bad.h5", noisy_recording, mutate=mutate)
    with pytest.raises(ValueError, match=match):
        read_recording(tmp_path / "bad.h5")


def test_wrong_joint_names_raise(tmp_path, noisy_recording):
    names = list(JOINT_NAMES)
    names[3] = "index_tip"
    _hw_like(tmp_path / "names.h5", noisy_recording)
    with h5py.File(tmp_path / "names.h5", "a") as f:
        f.attrs["joint_names"] = names
    with pytest.raises(ValueError, match=r"unknown \['index_tip'\].*missing \['index_3'\]"):
        read_recording(tmp_path / "names.h5")
    with h5py.File(tmp_path / "names.h5", "a") as f:
        del f.attrs["joint_names"]
    with pytest.raises(ValueError, match="joint_names"):
        read_recording(tmp_path / "names.h5")


def test_segment_outside_recording_raises(tmp_path, noisy_recording):
    short = lambda t, qt, q: (t[:400], qt[:400], q[:400])  # noqa: E731
    _hw_like(tmp_path / "cut.h5", noisy_recording, mutate=short, extra_row=False)
    with pytest.raises(ValueError, match="outside the recorded time"):
        read_recording(tmp_path / "cut.h5")


def test_reads_what_the_hardware_recorder_writes(tmp_path, noisy_recording):
    """A probe playback logged by copskin.hardware.recorder (Unix time, float32) reads back."""
    import yaml

    recorder = pytest.importorskip("copskin.hardware.recorder")
    rec = noisy_recording
    t0 = 1.7e9
    fields = {"time": recorder.Field((), "float64", "s"), "q": recorder.Field((16,), "float32", "rad"),
              "q_target": recorder.Field((16,), "float32", "rad")}
    attrs = {"kp": rec.kp, "kv": rec.kv, "plan_start": t0,
             "probe_segments": yaml.safe_dump([s.to_dict() for s in rec.segments])}
    with recorder.Recorder(tmp_path / "hw.h5", fields, attrs=attrs) as w:
        for i in range(len(rec.time)):
            w.append(time=t0 + rec.time[i], q=rec.q[i], q_target=rec.q_target[i])
    got = read_recording(tmp_path / "hw.h5")
    assert len(got.time) == len(rec.time) and got.segments == rec.segments
    assert np.allclose(got.time, rec.time, atol=1e-6) and np.allclose(got.q, rec.q, atol=1e-6)
