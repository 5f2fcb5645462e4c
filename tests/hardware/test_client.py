"""The XELA client against the emulator over loopback (127.0.0.1, ephemeral ports)."""

import math
import time

import numpy as np
import pytest

from copskin.hardware.calibration import XelaCalibration
from copskin.hardware.protocol import encode_whole
from copskin.hardware.sources import ResponseSource, ScriptedPresses, StaticForces, TaxelResponse
from copskin.hardware.xela import XelaClient, backoff_delays

WAIT = 5.0  # s, upper bound of every wait (never reached when the code works)


def frames_at_least(n):
    return lambda s: s.accepted >= n


@pytest.mark.parametrize("fmt", ["whole", "module"])
def test_decode_exact_counts_and_newtons(fmt, skin, servers, clients):
    """Counts arrive bit-exact; newtons invert offset, gain, sign and the true rotations up to
    the rounding of the counts (½ count / gain per taxel axis)."""
    src = ResponseSource(ScriptedPresses(rate=100.0), skin, rate=100.0)
    emu = servers(src, format=fmt)
    cl = clients(emu.url, calibration=skin.truth, tare_on_connect=False)
    assert cl.wait_for(frames_at_least(10), WAIT)
    f = cl.latest()
    assert f.source == "counts" and f.valid.all()
    forces_true = src.force_source.forces(f.seq, 0.0)  # seq == tick index (seq_start 0)
    counts_true, _ = skin.counts(forces_true)
    np.testing.assert_array_equal(f.counts, counts_true)
    np.testing.assert_allclose(f.forces_t, (counts_true - skin.truth.offset) * skin.truth.sign / skin.truth.gain,
                               rtol=0, atol=1e-12)
    bound = math.sqrt(3) * 0.5 / skin.truth.gain.min()  # rotated quantisation, per component
    err = np.abs(f.forces - forces_true).max()
    assert err <= bound, (err, bound)
    assert np.abs(forces_true).max() > 0.1  # the presses are on: the check is not vacuous
    # the same frame decoded with nominal rotations is off by the 8° rotation error
    nominal_rot = skin.truth.with_rotations(XelaCalibration.nominal_for().rotations)
    err_nominal = np.abs(nominal_rot.taxel_to_sensor(f.forces_t) - forces_true).max()
    assert err_nominal > 20 * bound
    # per-module views are the module-order rows
    np.testing.assert_array_equal(f.module("index_tip"), f.forces[cl.layout.slice("index_tip")])
    st = cl.stats()
    assert st.welcomes == 1 and st.total_rejected == 0 and st.regressions == 0 and st.connections == 1
    assert st.internal_errors == 0 and st.callback_errors == 0


def test_server_calibrated_field_used_when_present(servers, clients):
    skin = TaxelResponse.randomized(seed=3, noise=2.0, emit_calibrated=True)
    src = ResponseSource(ScriptedPresses(rate=100.0), skin, rate=100.0)
    emu = servers(src)
    # a deliberately wrong counts calibration: it must not be used
    wrong = XelaCalibration.nominal_for().with_rotations(skin.truth.rotations)
    cl = clients(emu.url, calibration=wrong, tare_on_connect=False, use_server_calibration=True)
    assert cl.wait_for(frames_at_least(5), WAIT)
    f = cl.latest()
    assert f.source == "calibrated"
    np.testing.assert_allclose(f.forces_t, (f.counts - skin.truth.offset) * skin.truth.sign / skin.truth.gain,
                               rtol=0, atol=1e-12)
    # the counts path with this calibration would be off by the offset error (≫ 0.1 N)
    assert np.abs(wrong.counts_to_taxel_forces(f.counts) - f.forces_t).max() > 0.1


def test_tare_on_connect_and_on_demand(servers, clients):
    """At rest, a tare over K frames estimates the per-taxel offsets to noise/√K."""
    skin = TaxelResponse.randomized(seed=11, noise=3.5)
    emu = servers(ResponseSource(StaticForces(), skin), rate=200.0)
    nominal_gain = XelaCalibration.nominal_for().with_rotations(skin.truth.rotations)
    cl = clients(emu.url, calibration=nominal_gain, tare_on_connect=True, tare_frames=50)
    assert cl.wait_for(lambda s: s.accepted >= 52, WAIT)
    f = cl.latest()
    assert f.tared
    err = np.abs(cl.decoder.offset - skin.truth.offset).max()
    assert err < 6 * 3.5 / math.sqrt(50), err  # 6σ of the mean over 1104 values
    assert np.abs(f.forces).max() < 6 * 3.5 * math.sqrt(3) / 560  # rest reads ≈ 0 N (6σ)
    before = np.abs(f.forces_t).mean()
    offset = cl.tare(frames=20, timeout=WAIT)
    assert offset.shape == (368, 3) and np.abs(offset - skin.truth.offset).max() < 6 * 3.5 / math.sqrt(20)
    assert before < 0.01


def test_sequence_regressions_dropped_and_gaps_counted(layout):
    cl = XelaClient("ws://127.0.0.1:9", tare_on_connect=False)  # never started: drive _handle
    c = np.full((368, 3), 32768, np.uint16)
    for seq in (0, 1, 3, 2, 3, 10):
        cl._handle(encode_whole(seq, 1.0, c, layout), time.monotonic())
    st = cl.stats()
    assert (st.accepted, st.regressions, st.missed) == (4, 2, 1 + 6)
    assert cl.latest().seq == 10


def test_regressions_over_the_network(skin, servers, clients, layout):
    emu = servers(ResponseSource(StaticForces(), skin))
    cl = clients(emu.url, calibration=skin.truth, tare_on_connect=False)
    assert cl.wait_for(frames_at_least(3), WAIT)
    c = np.full((368, 3), 32768, np.uint16)
    seq = cl.latest().seq
    emu.inject(*(encode_whole(max(seq - k, 0), 1.0, c, layout) for k in range(4)))
    assert cl.wait_for(lambda s: s.regressions >= 4, WAIT)
    time.sleep(0.05)
    assert cl.stats().regressions == 4 and cl.stats().total_rejected == 0


def test_backoff_is_exponential_and_capped():
    d = backoff_delays(0.05, 0.4)
    assert [next(d) for _ in range(6)] == [0.05, 0.1, 0.2, 0.4, 0.4, 0.4]


def test_reconnect_after_server_restart(skin, servers, clients):
    """The server goes away and comes back on the same port with its sequence restarted at
    0: the client reconnects by itself and accepts the new frames (no false regressions);
    it does not re-tare on reconnection (the hand may be loaded by then)."""
    emu = servers(ResponseSource(StaticForces(), skin))
    port = emu.port
    cl = clients(emu.url, calibration=skin.truth, tare_on_connect=True, tare_frames=5)
    assert cl.wait_for(frames_at_least(20), WAIT)
    offset = cl.decoder.offset.copy()
    emu.stop_background()
    assert cl.wait_for(lambda s: not s.connected, WAIT)
    time.sleep(0.6)  # several failed attempts: back-off grows to its cap (0.4 s)
    attempts_down = cl.stats().attempts
    n_before = cl.stats().accepted
    load = np.zeros((368, 3))
    load[cl.layout.slice("index_tip")] = [0.0, 0.0, 0.5]
    t0 = time.monotonic()
    emu2 = servers(ResponseSource(StaticForces(load), skin), port=port)
    assert cl.wait_for(lambda s: s.accepted > n_before + 10, WAIT)
    reconnect_s = time.monotonic() - t0
    st = cl.stats()
    assert st.connections == 2 and st.regressions == 0 and attempts_down >= 3
    assert cl.latest().seq <= emu2.seq and cl.latest().seq < 100  # frames of the new server
    np.testing.assert_array_equal(cl.decoder.offset, offset)  # no re-tare under load
    np.testing.assert_allclose(cl.latest().module("index_tip"), load[cl.layout.slice("index_tip")], atol=2e-3)
    print(f"reconnect after restart: {reconnect_s * 1e3:.0f} ms (back-off cap 0.4 s)")
    assert reconnect_s < 0.4 + 1.0


def test_staleness_detected_within_two_control_periods(skin, servers, clients):
    """A control loop polling is_stale() every period P (stale_after = P) sees a stalled
    stream at the first or second iteration after the stall, and recovers on resume."""
    P = 0.1
    emu = servers(ResponseSource(StaticForces(), skin), rate=100.0)
    cl = clients(emu.url, calibration=skin.truth, tare_on_connect=False, stale_after=P)
    assert cl.wait_for(frames_at_least(5), WAIT)
    assert not cl.is_stale()
    emu.pause()
    detected = None
    for i in range(1, 11):
        time.sleep(P)
        if cl.is_stale():
            detected = i
            break
    assert detected is not None and detected <= 2, detected
    assert cl.wait_for(lambda s: s.stale_events >= 1, WAIT)
    emu.resume()
    n = cl.stats().accepted
    assert cl.wait_for(frames_at_least(n + 3), WAIT)
    assert not cl.is_stale()


def test_bad_arguments_are_named():
    with pytest.raises(ValueError, match="url"):
        XelaClient("http://x")
    with pytest.raises(ValueError, match="stale_after"):
        XelaClient("ws://127.0.0.1:1", stale_after=0)
    with pytest.raises(ValueError, match="backoff_max"):
        XelaClient("ws://127.0.0.1:1", backoff_initial=1.0, backoff_max=0.5)
    with pytest.raises(ValueError, match="tare_frames"):
        XelaClient("ws://127.0.0.1:1", tare_frames=0)


def test_on_frame_callback_sees_every_frame_and_survives_errors(skin, servers, clients):
    emu = servers(ResponseSource(StaticForces(), skin))
    seqs = []

    def cb(frame):
        seqs.append(frame.seq)
        if frame.seq % 3 == 0:
            raise RuntimeError("callback bug")

    cl = clients(emu.url, calibration=skin.truth, tare_on_connect=False, on_frame=cb)
    assert cl.wait_for(frames_at_least(12), WAIT)
    emu.pause()
    time.sleep(0.1)  # let frames in flight land before comparing
    st = cl.stats()
    n = len(seqs)
    assert n == st.accepted
    assert n >= 12 and seqs == sorted(seqs) and len(set(seqs)) == n
    assert st.callback_errors == sum(1 for s in seqs if s % 3 == 0) and st.connected


def test_repeated_sequence_accepted_only_while_server_time_advances(layout):
    """Issue 17: a repeated 'message' with a later server time is accepted (repeats); the same
    time again, or a 'message' that goes backwards even with a later time, is dropped."""
    cl = XelaClient("ws://127.0.0.1:9", tare_on_connect=False)  # never started: drive _handle
    c = np.full((368, 3), 32768, np.uint16)
    frames = [(5, 1.00), (5, 1.01), (5, 1.02), (5, 1.02), (4, 1.50), (6, 1.60), (6, 1.55)]
    accepted = [cl._handle(encode_whole(s, t, c, layout), time.monotonic()) for s, t in frames]
    assert accepted == [True, True, True, False, False, True, False]
    st = cl.stats()
    assert (st.accepted, st.repeats, st.regressions, st.missed) == (4, 2, 3, 0)
    assert cl.latest().seq == 6 and cl.latest().time == 1.60


def test_dropped_frames_are_logged_rate_limited(layout, caplog):
    import logging

    cl = XelaClient("ws://127.0.0.1:9", tare_on_connect=False, reject_log_period=60.0)
    c = np.full((368, 3), 32768, np.uint16)
    with caplog.at_level(logging.WARNING, logger="copskin.hardware.xela"):
        for seq in (10, 3, 4, 5):
            cl._handle(encode_whole(seq, 1.0 + seq, c, layout), time.monotonic())
    lines = [r.getMessage() for r in caplog.records if "dropped" in r.getMessage()]
    assert len(lines) == 1 and "message 3 after 10" in lines[0] and "so far" in lines[0]
    assert cl.stats().regressions == 3 and "3 dropped for their sequence number" in cl.explain()
