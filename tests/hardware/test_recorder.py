"""The HDF5 recorder: schema, round trip, survival of SIGKILL, and replay through the emulator."""

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from copskin.hardware.recorder import (JOINT_NAMES, SCHEMA, Field, Recorder, hardware_fields, read_recording,
                                       tactile_row)
from copskin.hardware.sources import ReplaySource

ROOT = Path(__file__).resolve().parents[2]


def _row(i: int) -> dict:
    rng = np.random.default_rng(i)
    return dict(time=1.7e9 + i * 0.01, xela_seq=i, xela_time=1.7e9 + i * 0.01,
                counts=rng.integers(0, 65536, (368, 3)).astype(np.uint16),
                taxels=rng.normal(size=(368, 3)), cop_force=rng.normal(size=(18, 3)),
                cop_point=rng.normal(size=(18, 3)) * 0.01, cop_active=rng.random(18) > 0.5,
                q=rng.normal(size=16), tau=rng.normal(size=16), q_target=rng.normal(size=16),
                action=rng.uniform(-1, 1, 16))


def test_round_trip_schema(tmp_path):
    p = tmp_path / "run.h5"
    with Recorder(p, hardware_fields(), flush_period=0.05, attrs={"policy": "none"}) as rec:
        for i in range(130):
            rec.append(**_row(i))
    r = read_recording(p)
    assert r.rows == 130 and r.attrs["schema"] == SCHEMA and r.attrs["policy"] == "none"
    assert r.joint_names == JOINT_NAMES and JOINT_NAMES[4] == "middle_0" and JOINT_NAMES[15] == "thumb_3"
    assert r.attrs["taxel_order"] == "modules" and r.attrs["module_names"][3] == "index_tip"
    assert r.units["tau"] == "N·m" and r.units["q"] == "rad" and r.units["counts"] == "counts"
    for i in (0, 64, 129):  # exact for integer fields, float32 precision for forces
        row = _row(i)
        np.testing.assert_array_equal(r["counts"][i], row["counts"])
        np.testing.assert_array_equal(r["cop_active"][i], row["cop_active"])
        np.testing.assert_allclose(r["taxels"][i], row["taxels"], rtol=1e-6)
        assert r["time"][i] == row["time"] and r["xela_seq"][i] == i
    assert r["counts"].dtype == np.uint16 and r["q"].shape == (130, 16)


def test_bad_rows_named(tmp_path):
    with Recorder(tmp_path / "a.h5", {"q": Field((16,), "float32"), "time": Field()}) as rec:
        with pytest.raises(ValueError, match="missing fields \\['time'\\]"):
            rec.append(q=np.zeros(16))
        with pytest.raises(ValueError, match="append q: expected shape"):
            rec.append(q=np.zeros(15), time=0.0)
        with pytest.raises(ValueError, match="undeclared"):
            rec.append(q=np.zeros(16), time=0.0, tau=1)
    with pytest.raises(ValueError, match="exists"):
        Recorder(tmp_path / "a.h5", {"time": Field()})
    with pytest.raises(ValueError, match="flush_period"):
        Recorder(tmp_path / "b.h5", {"time": Field()}, flush_period=0)


CHILD = textwrap.dedent("""
    import sys, time, numpy as np
    from copskin.hardware.recorder import Recorder, Field
    rec = Recorder(sys.argv[1], {"time": Field(), "q": Field((16,), "float32"),
                                 "counts": Field((368, 3), "uint16")}, flush_period=0.1)
    i = 0
    while True:
        rec.append(time=float(i), q=np.full(16, i, np.float32), counts=np.full((368, 3), i % 65536, np.uint16))
        i += 1
        if i % 10 == 0:
            print(i, rec.rows, flush=True)   # appended, durable (flushed)
        time.sleep(0.002)
""")


def test_recorder_survives_sigkill(tmp_path):
    p = tmp_path / "killed.h5"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen([sys.executable, "-c", CHILD, str(p)], stdout=subprocess.PIPE, text=True, env=env)
    try:
        appended = durable = 0
        deadline = time.monotonic() + 20
        while durable < 150 and time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line:
                break
            appended, durable = map(int, line.split())
        assert durable >= 150, "the child never flushed"
        proc.send_signal(signal.SIGKILL)
        proc.wait(5)
    finally:
        if proc.poll() is None:
            proc.kill()
    r = read_recording(p)
    # everything flushed before the kill reads back; what was lost is at most the buffer
    assert r.rows >= durable
    np.testing.assert_array_equal(r["time"], np.arange(r.rows, dtype=float))
    np.testing.assert_array_equal(r["q"][:, 0], np.arange(r.rows))
    np.testing.assert_array_equal(r["counts"][:, 5, 2], np.arange(r.rows) % 65536)


def test_replay_through_the_emulator(tmp_path, skin, servers, clients):
    """A recording's raw counts come back over the wire exactly, frame after frame."""
    p = tmp_path / "rec.h5"
    rows = [_row(i) for i in range(40)]
    with Recorder(p, hardware_fields(), flush_period=1.0) as rec:
        for row in rows:
            rec.append(**row)
    src = ReplaySource(p, loop=False)
    assert len(src) == 40 and src.rate == pytest.approx(100.0)
    emu = servers(src, rate=200.0, hold_until_client=True)
    seen = {}

    cl = clients(emu.url, tare_on_connect=False)
    assert cl.wait_for(lambda s: s.accepted >= 1, 5.0)
    deadline = time.monotonic() + 5
    while time.monotonic() < deadline and not emu.finished:
        f = cl.latest()
        seen[f.seq] = f.counts
        time.sleep(0.001)
    assert emu.finished and len(seen) >= 3
    for seq, counts in seen.items():
        np.testing.assert_array_equal(counts, rows[seq]["counts"])


def test_tactile_row_from_a_decoded_frame(tmp_path, skin, layout):
    """A decoded frame and its CoP fill the tactile fields; the row reads back."""
    from copskin.hardware.protocol import encode_whole, parse_frame
    from copskin.hardware.sources import ScriptedPresses
    from copskin.hardware.xela import XelaDecoder
    from copskin.tactile import xela
    from copskin.tactile.multi import MultiCoPModel
    import torch

    counts, _ = skin.counts(ScriptedPresses().forces(30, 0.0))
    frame = XelaDecoder(skin.truth).decode(parse_frame(encode_whole(30, 5.0, counts, layout), layout), 0.0)
    cop = MultiCoPModel(xela.allegro_right()).taxels_to_cop(
        [torch.from_numpy(frame.forces[layout.slice(n)]) for n in layout.names])
    assert int(cop.active.sum()) == 4  # the four pressed fingertips
    p = tmp_path / "t.h5"
    with Recorder(p, hardware_fields()) as rec:
        rec.append(time=1.0, q=np.zeros(16), tau=np.zeros(16), q_target=np.zeros(16), action=np.zeros(16),
                   **tactile_row(frame, cop))
    r = read_recording(p)
    np.testing.assert_array_equal(r["counts"][0], counts)
    np.testing.assert_array_equal(r["cop_active"][0], cop.active.numpy())
    np.testing.assert_allclose(r["cop_force"][0], cop.force.numpy(), rtol=1e-6, atol=1e-7)
