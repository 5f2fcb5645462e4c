"""The client against frames shaped like recorded real XELA server messages (realserver.py),
one scenario per defect of issue 17: idle stream, press, positional keys, stall with the socket
open, close mid-stream, repeated sequence numbers, 5 Hz, calibrated-on, left hand."""

import logging
import math
import time

import numpy as np
import pytest

from copskin.hardware.calibration import XelaCalibration
from copskin.hardware.protocol import Layout, parse_frame
from copskin.hardware.tare import NotAtRest

WAIT = 5.0


def test_idle_real_hand_reads_zero_only_after_a_tare(real_servers, clients):
    """Idle z counts near 36 600: the nominal offset reads ≈ −5.2 N per taxel (phantom touch);
    the tare on connect brings every taxel to noise level."""
    srv = real_servers(fmt="whole", rate=100.0, noise=3.0)
    raw = clients(srv.url, tare_on_connect=False)
    tared = clients(srv.url, tare_on_connect=True, tare_frames=30, tare_max_spread=150.0)
    assert raw.wait_for(lambda s: s.accepted >= 5, WAIT) and tared.wait_for(lambda s: s.accepted >= 35, WAIT)
    fz = raw.latest().forces_t[:, 2]
    assert -6.0 < fz.mean() < -4.5  # (32768 − 36600) / 700 = −5.47 N, ± the per-taxel spread
    f = tared.latest()
    assert f.tared and np.abs(f.forces_t).max() < 6 * 3.0 / 700 * 1.5  # noise-level (6σ, + tare error)
    np.testing.assert_allclose(tared.decoder.offset, srv.idle, atol=6 * 3.0 / math.sqrt(30) + 0.5)
    # the server's temperature arrives per taxel and becomes the tare's reference
    assert f.temp is not None and 305.0 <= f.temp.min() and f.temp.max() <= 305.07
    assert tared.decoder.temp_ref is not None and abs(tared.decoder.temp_ref.mean() - f.temp.mean()) < 1e-9


def test_press_after_tare_reads_on_the_pressed_module_only(real_servers, clients):
    srv = real_servers(fmt="whole", rate=100.0)
    cl = clients(srv.url, tare_on_connect=True, tare_frames=20, tare_max_spread=150.0)
    assert cl.wait_for(lambda s: s.accepted >= 25, WAIT)
    srv.press("middle_tip", 1400.0)  # counts rise under pressure: 2 N at nominal gain
    n = cl.stats().accepted
    assert cl.wait_for(lambda s: s.accepted >= n + 5, WAIT)
    fz = cl.latest().forces_t[:, 2]
    sl = cl.layout.slice("middle_tip")
    np.testing.assert_allclose(fz[sl], -2.0, atol=0.05)  # library convention: a press is f_T,z < 0
    assert np.abs(np.delete(fz, np.r_[sl])).max() < 0.05


def test_tare_refused_when_not_at_rest(real_servers, clients):
    srv = real_servers(fmt="whole", rate=100.0)
    cl = clients(srv.url, tare_on_connect=False)  # the default tare_max_spread: 150 counts
    assert cl.wait_for(lambda s: s.accepted >= 3, WAIT)
    before = cl.decoder.offset.copy()
    fut = cl.request_tare(20)
    time.sleep(0.05)
    srv.press("index_tip", 800.0)  # a touch during the window
    with pytest.raises(NotAtRest, match="index_tip"):
        fut.result(WAIT)
    np.testing.assert_array_equal(cl.decoder.offset, before)  # offsets kept
    srv.press(None)


def test_positional_per_module_server_is_read_by_position(real_servers, clients):
    """Real per-module servers key sensors '1', '2', … by position: every frame is accepted
    and each module's counts land in its own rows (today: all rejected as unknown_sensor)."""
    srv = real_servers(fmt="module", rate=100.0, noise=0.0)
    srv.press("ring_tip", 1000.0)
    cl = clients(srv.url, tare_on_connect=False)
    assert cl.wait_for(lambda s: s.accepted >= 10, WAIT)
    st = cl.stats()
    assert st.total_rejected == 0
    f = cl.latest()
    np.testing.assert_array_equal(f.counts, np.rint(srv.idle + srv.extra).astype(np.uint16))
    raw = parse_frame(srv.frame(), cl.layout)
    assert raw.keys == "position" and raw.format == "module"


def test_positional_keys_with_another_wiring_are_named(real_servers, clients):
    """A server whose order differs from the default is refused with the position and the
    fix named; an explicit layout (server.sensor_keys) reads it."""
    order = list(reversed(Layout.allegro_right().position_keys.values()))
    srv = real_servers(fmt="module", rate=100.0, noise=0.0, position_order=order)
    bad = clients(srv.url, tare_on_connect=False)
    assert bad.wait_for(lambda s: s.total_rejected >= 3, WAIT)
    assert "sensor_keys" in bad.explain() and "bad_length" in bad.explain()
    keys = {str(i + 1): n for i, n in enumerate(order)}
    cal = XelaCalibration.from_dict({"format": "copskin.xela_calibration/1", "server": {"sensor_keys": keys}})
    good = clients(srv.url, calibration=cal, tare_on_connect=False)
    assert good.wait_for(lambda s: s.accepted >= 3, WAIT)
    np.testing.assert_array_equal(good.latest().counts, np.rint(srv.idle).astype(np.uint16))


def test_rejections_are_logged_with_reason_and_example(real_servers, clients, caplog):
    """A left hand against the right-hand layout: every frame refused as wrong_hand; the log
    says so once (rate-limited), with an example, and explain() names it."""
    srv = real_servers(fmt="whole", rate=100.0, hand="left")
    with caplog.at_level(logging.WARNING, logger="copskin.hardware.xela"):
        cl = clients(srv.url, tare_on_connect=False, reject_log_period=60.0)
        assert cl.wait_for(lambda s: s.rejected["wrong_hand"] >= 20, WAIT)
    lines = [r.getMessage() for r in caplog.records if "rejected" in r.getMessage()]
    assert len(lines) == 1 and "wrong_hand" in lines[0] and "XR23AHLCPP" in lines[0] and '"message"' in lines[0]
    text = cl.explain()
    assert "0 frames accepted" in text and "rejected as wrong_hand" in text and "left hand" in text


def test_stalled_socket_is_closed_and_reconnected(real_servers, clients):
    """The server stops sending with its socket open: after recv_timeout the client closes,
    counts a timeout and reconnects; frames flow again on resume."""
    srv = real_servers(fmt="whole", rate=100.0)
    cl = clients(srv.url, tare_on_connect=False, recv_timeout=0.3)
    assert cl.wait_for(lambda s: s.accepted >= 5, WAIT)
    srv.stall()
    assert cl.wait_for(lambda s: s.timeouts >= 1 and s.connections >= 2, WAIT)
    assert "stalled" in cl.stats().last_error
    srv.resume()
    n = cl.stats().accepted
    assert cl.wait_for(lambda s: s.accepted >= n + 5, WAIT)


def test_close_mid_stream_reconnects(real_servers, clients):
    srv = real_servers(fmt="whole", rate=100.0)
    cl = clients(srv.url, tare_on_connect=False)
    assert cl.wait_for(lambda s: s.accepted >= 5, WAIT)
    srv.close_clients()
    assert cl.wait_for(lambda s: s.connections >= 2, WAIT)
    n = cl.stats().accepted
    assert cl.wait_for(lambda s: s.accepted >= n + 5, WAIT)


def test_constant_sequence_number_accepted_when_time_advances(real_servers, clients, caplog):
    """The vendor simulator never increments 'message': frames are accepted while the server
    time advances (today: one frame per connection), with one warning."""
    srv = real_servers(fmt="whole", rate=100.0, seq="constant")
    with caplog.at_level(logging.WARNING, logger="copskin.hardware.xela"):
        cl = clients(srv.url, tare_on_connect=False)
        assert cl.wait_for(lambda s: s.accepted >= 20, WAIT)
    st = cl.stats()
    assert st.repeats >= 19 and st.regressions == 0
    assert sum("repeats 'message'" in r.getMessage() for r in caplog.records) == 1


def test_five_hz_server_rate_measured(real_servers, clients):
    from copskin.hardware.bringup import derive_max_age, measure_rate

    srv = real_servers(fmt="whole", rate=5.0)
    cl = clients(srv.url, tare_on_connect=False)
    assert cl.wait_for(lambda s: s.accepted >= 1, WAIT)
    rate = measure_rate(cl, 1.2)
    assert 3.5 < rate < 5.5  # 5 Hz scheduled; sleep-based, so slower under load, never faster
    assert derive_max_age(rate) == pytest.approx(2.5 / rate) and derive_max_age(rate) > 0.45


def test_calibrated_on_server_uses_its_sign_only_when_asked(real_servers, clients):
    """The server's calibration is on and its z sign is the opposite of the library's: by
    default the counts are used (never mixed); with the file's calibrated_sign the server's
    newtons agree with the counts path."""
    srv = real_servers(fmt="whole", rate=100.0, noise=0.0, calibrated_sign=[1, 1, -1])
    srv.press("index_tip", 1400.0)
    cl = clients(srv.url, tare_on_connect=False, calibration=XelaCalibration.nominal_for().with_offset(np.rint(srv.idle)))
    assert cl.wait_for(lambda s: s.accepted >= 3, WAIT)
    f = cl.latest()
    sl = cl.layout.slice("index_tip")
    assert f.source == "counts"
    np.testing.assert_allclose(f.forces_t[sl, 2], -2.0, atol=1e-9)
    raw = parse_frame(srv.frame(), cl.layout)
    assert np.allclose(raw.calibrated[sl, 2], +2.0)  # the server's convention: + for a press
    base = XelaCalibration.nominal_for()
    cal = XelaCalibration(base.layout, base.offset, base.gain, base.sign, base.rotations, use_server=True,
                          server_sign=[1, 1, -1])
    cs = clients(srv.url, tare_on_connect=False, calibration=cal)
    assert cs.wait_for(lambda s: s.accepted >= 3, WAIT)
    g = cs.latest()
    assert g.source == "calibrated"
    np.testing.assert_allclose(g.forces_t[sl, 2], -2.0, atol=1e-9)


def test_required_server_calibration_missing_is_refused(real_servers, clients):
    srv = real_servers(fmt="whole", rate=100.0)  # no 'calibrated', as by default
    base = XelaCalibration.nominal_for()
    cal = XelaCalibration(base.layout, base.offset, base.gain, base.sign, base.rotations, use_server=True)
    cl = clients(srv.url, tare_on_connect=False, calibration=cal)
    assert cl.wait_for(lambda s: s.rejected["no_calibrated"] >= 3, WAIT)
    assert cl.stats().accepted == 0


def test_server_that_never_answers_pings_is_dropped(layout, clients):
    """A server that keeps sending but never reads (so never answers a ping): the keep-alive
    closes the connection after ping_timeout and the client reconnects, although frames flow."""
    import base64
    import hashlib
    import socket
    import threading

    from copskin.hardware.protocol import encode_whole

    stop = threading.Event()
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen()
    srv.settimeout(0.2)
    payload = encode_whole(1, 1.0, np.full((368, 3), 33000, np.uint16), layout).encode()

    def frame(seq):  # one unmasked text frame (server to client), 64-bit length
        body = payload.replace(b'"message": 1,', f'"message": {seq},'.encode(), 1)
        return bytes([0x81, 127]) + len(body).to_bytes(8, "big") + body

    def handle(conn):
        req = b""
        while b"\r\n\r\n" not in req:
            req += conn.recv(4096)
        key = next(line.split(b":", 1)[1].strip() for line in req.split(b"\r\n")
                   if line.lower().startswith(b"sec-websocket-key"))
        accept = base64.b64encode(hashlib.sha1(key + b"258EAFA5-E914-47DA-95CA-C5AB0DC85B11").digest())
        conn.sendall(b"HTTP/1.1 101 Switching Protocols\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                     b"Sec-WebSocket-Accept: " + accept + b"\r\n\r\n")
        seq = 0
        try:
            while not stop.is_set():  # never reads again: pings go unanswered
                seq += 1
                conn.sendall(frame(seq))
                time.sleep(0.02)
        except OSError:
            pass
        finally:
            conn.close()

    def accept_loop():
        while not stop.is_set():
            try:
                conn, _ = srv.accept()
            except socket.timeout:
                continue
            threading.Thread(target=handle, args=(conn,), daemon=True).start()

    threading.Thread(target=accept_loop, daemon=True).start()
    try:
        cl = clients(f"ws://127.0.0.1:{srv.getsockname()[1]}", tare_on_connect=False, recv_timeout=30.0,
                     ping_interval=0.2, ping_timeout=0.3)
        assert cl.wait_for(lambda s: s.accepted >= 3, WAIT)
        assert cl.wait_for(lambda s: s.connections >= 2, WAIT)
        st = cl.stats()
        assert st.timeouts == 0 and "ping" in st.last_error.lower(), st.last_error
    finally:
        stop.set()
        srv.close()
