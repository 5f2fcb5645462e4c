"""The replay timeline (slider row <-> time, pause, speed, loop), the force trace, and reading
recordings for the viewer."""

from __future__ import annotations

import numpy as np
import pytest

from copskin.viz.timeline import Timeline, Trace

TIMES = 100.0 + np.array([0.0, 0.1, 0.2, 0.35, 0.5])


def test_slider_row_and_time_map_both_ways():
    tl = Timeline(TIMES)
    assert tl.duration == pytest.approx(0.5) and tl.dt == pytest.approx(0.125)  # median of .1 .1 .15 .15
    for i in range(len(tl)):
        assert tl.index_at(tl.time_of(i)) == i
    assert tl.index_at(0.3) == 2  # the last row at or before 0.3 s
    assert tl.index_at(0.3499) == 2 and tl.index_at(0.35) == 3
    assert tl.index_at(-5.0) == 0 and tl.index_at(99.0) == 4
    assert tl.time_of(3) == pytest.approx(0.35)
    with pytest.raises(ValueError, match="index"):
        tl.time_of(5)


def test_playback_speed_pause_seek_and_loop():
    tl = Timeline(TIMES, speed=2.0)
    assert tl.position(10.0) == 0.0  # first call anchors at 0
    assert tl.position(10.1) == pytest.approx(0.2) and tl.index(10.1) == 2
    tl.pause(10.1)
    assert tl.position(11.0) == pytest.approx(0.2)  # frozen while paused
    tl.seek_index(3, 11.0)
    assert tl.position(12.0) == pytest.approx(0.35)
    tl.resume(12.0)
    tl.set_speed(0.5, 12.0)
    assert tl.position(12.2) == pytest.approx(0.45)
    # loop period = duration + one median period: 0.625 s; 0.45 + 0.5 * 0.5 = 0.7 -> 0.075
    assert tl.position(12.7) == pytest.approx(0.075) and tl.index(12.7) == 0
    once = Timeline(TIMES, loop=False)
    once.position(0.0)
    assert once.position(9.0) == pytest.approx(0.5) and once.index(9.0) == 4


@pytest.mark.parametrize("kw, name", [
    (dict(times=[0.0, 0.2, 0.1]), "times"), (dict(times=[]), "times"), (dict(times=[0.0, np.nan]), "times"),
    (dict(times=[0.0, 1.0], speed=0.0), "speed"), (dict(times=[0.0, 1.0], speed=float("inf")), "speed"),
])
def test_bad_timeline_input_names_the_argument(kw, name):
    with pytest.raises(ValueError, match=name):
        Timeline(**kw)


def test_trace_keeps_the_last_seconds_and_restarts_when_time_goes_back():
    tr = Trace(2, seconds=1.0)
    for k in range(30):
        tr.add(0.125 * k, [k, -k])  # exact binary times: 0 .. 3.625 s
    t, v = tr.arrays()
    np.testing.assert_array_equal(t, np.arange(-8, 1) * 0.125)  # 2.625 .. 3.625 s, made relative
    np.testing.assert_allclose(v[-1], [29, -29])
    tr.add(0.5, [1, 1])  # a replay looped
    t, v = tr.arrays()
    assert len(t) == 1
    with pytest.raises(ValueError, match="values"):
        tr.add(0.6, [1, 2, 3])


def make_press_recording(path, rows: int = 100, rate: float = 50.0, period: float = 2.0, modules=("index_tip",)):
    """A recording of the hardware schema made with the project's emulator pieces: scripted CoP
    presses (``ScriptedPresses``: module phase 0, so row 0 is at rest and row ``rate * period
    / 2`` is the full press) seen through a nominal, noiseless skin; ``time``, ``counts``, ``q``.
    Returns the sensor-frame forces that made each row ``(rows, 368, 3)``."""
    from copskin.hardware.calibration import XelaCalibration
    from copskin.hardware.recorder import Field, Recorder
    from copskin.hardware.sources import ResponseSource, ScriptedPresses, TaxelResponse

    presses = ScriptedPresses(modules=modules, rate=rate, period=period)
    src = ResponseSource(presses, TaxelResponse(XelaCalibration.nominal_for(), noise=0.0), rate=rate)
    fields = {"time": Field((), "f8", "s"), "counts": Field((368, 3), "u2", "counts", "taxel"),
              "q": Field((16,), "f8", "rad")}
    truth = []
    q0 = np.array([0.0, 0.3, 0.3, 0.3] * 3 + [0.6, 0.3, 0.3, 0.3])
    with Recorder(path, fields) as rec:
        for i in range(rows):
            truth.append(presses.forces(i, 0.0))
            counts, _ = src.frame(i, 0.0)
            rec.append(time=np.array(1.7e9 + i / rate), counts=counts, q=q0 + 0.1 * np.sin(i / 10))
    return np.stack(truth)


def test_replay_decodes_counts_to_the_forces_that_made_them(tmp_path):
    pytest.importorskip("h5py")
    from copskin.viz.sources import ReplaySource, load_replay

    path = tmp_path / "press.h5"
    truth = make_press_recording(path, rows=60)
    data = load_replay(path)
    assert data.kind == "counts" and data.forces.shape == (60, 368, 3)
    # nominal skin: counts are rounded, so each axis is within half a count (1/1400 N) of the truth
    np.testing.assert_allclose(data.forces, truth, atol=0.5 / 700 * 1.8)
    assert np.abs(data.forces[0]).max() < 2e-3 and np.abs(data.forces[50]).max() > 0.2
    np.testing.assert_allclose(data.times - data.times[0], np.arange(60) / 50.0, atol=1e-6)
    tared = load_replay(path, tare_rows=1)  # row 0 is at rest: the tare removes the rounding there
    assert np.abs(tared.forces[0]).max() == 0.0
    src = ReplaySource(data, clock=lambda: 0.0)
    assert src.latest().seq == 0
    src.timeline.seek_index(25, 0.0)
    snap = src.latest()
    assert snap.seq == 25 and snap.time == pytest.approx(0.5)
    np.testing.assert_allclose(snap.q, data.q[25])
    assert src.status()["rate_hz"] == pytest.approx(50.0)
    with pytest.raises(ValueError, match="tare_rows"):
        load_replay(path, tare_rows=61)


def test_replay_of_a_calibration_recording_turns_taxel_frames_into_the_sensor_frame(tmp_path):
    """A single-finger calibration recording: the module's raw taxel-frame forces become
    sensor-frame forces R_i f_T in its rows of module order, the finger's joints its columns."""
    pytest.importorskip("h5py")
    from copskin.calibration.dataset import CalibrationRecording, save_recording
    from copskin.robot.hand_data import JOINT_NAMES
    from copskin.tactile.xela import allegro_right, module_slices
    from copskin.viz.sources import load_replay

    rng = np.random.default_rng(0)
    n = 6
    f_t = rng.normal(0, 0.2, (n, 16, 3))
    q = rng.uniform(0, 0.5, (n, 4))
    rec = CalibrationRecording(q=q, tau=np.zeros((n, 4)), taxel_forces=f_t, time=np.arange(n) * 0.01,
                               module="middle_middle", finger="middle")
    save_recording(rec, tmp_path / "cal.h5")
    data = load_replay(tmp_path / "cal.h5")
    R = allegro_right()["middle_middle"].rotations_np
    sl = module_slices()["middle_middle"]
    np.testing.assert_allclose(data.forces[:, sl], np.einsum("nij,tnj->tni", R, f_t), atol=1e-6)
    assert np.abs(np.delete(data.forces, np.arange(sl.start, sl.stop), axis=1)).max() == 0.0
    cols = [JOINT_NAMES.index(f"middle_{k}") for k in range(4)]
    np.testing.assert_allclose(data.q[:, cols], q)
    assert np.abs(np.delete(data.q, cols, axis=1)).max() == 0.0
    assert data.kind == "calibration (middle_middle)"
