"""``copskin hw check``: the idle statistics, the sign test, and the verb against a server with
real message shapes (realserver.py), writing the calibration file deploy reads."""

import threading

import numpy as np
import pytest

from copskin.hardware.calibration import XelaCalibration
from copskin.hardware.check import analyze_idle, calibration_from_check, detect_press
from copskin.hardware.protocol import Layout

LAYOUT = Layout.allegro_right()
T = LAYOUT.num_taxels


def idle_frames(F=200, sigma=4.0, seed=0):
    rng = np.random.default_rng(seed)
    level = np.full((T, 3), 33000.0)
    level[:, 2] = 36600.0
    c = np.rint(level + rng.normal(0, sigma, (F, T, 3)))
    c[:, 7, 1] = 65535  # dead: pinned at full scale on one axis
    c[:, 40] = c[0, 40]  # stuck: no change on any axis
    return c, level


def test_analyze_idle_levels_noise_dead_stuck_rate_and_sequence():
    c, level = idle_frames()
    seqs = np.r_[np.arange(100), 99, np.arange(101, 200)]  # 99 repeated once, then a step of 2
    rep = analyze_idle(c, np.arange(200) / 50.0, seqs, np.full((200, T), 301.0))
    assert rep.rate_hz == pytest.approx(50.0) and rep.frames == 200
    np.testing.assert_allclose(rep.mean[100:], level[100:], atol=6 * 4.0 / np.sqrt(200))
    np.testing.assert_allclose(np.median(rep.std[100:]), 4.0, rtol=0.05)
    assert np.flatnonzero(rep.dead).tolist() == [7] and np.flatnonzero(rep.stuck).tolist() == [40]
    assert rep.seq_steps == {1: 197, 0: 1, 2: 1}
    np.testing.assert_allclose(rep.temp, 301.0)


@pytest.mark.parametrize("direction", [+1, -1])
def test_sign_test_finds_the_pressed_taxel_and_its_sign(direction):
    c, _ = idle_frames()
    rep = analyze_idle(c, np.arange(200) / 50.0, np.arange(200))
    press = c[:20].copy()
    row = LAYOUT.slice("ring_tip").start + 11
    press[8:, row, 2] += direction * 900
    press[8:, row + 1, 2] += direction * 400  # a neighbour moves less
    server = np.zeros((20, T, 3))
    server[8:, row, 2] = direction * 1.3  # this server: + with the counts
    res = detect_press(rep, press, list(server), LAYOUT)
    assert res.row == row and res.module == "ring_tip" and res.dz == pytest.approx(direction * 900, abs=10)
    assert res.sign_z == -direction  # counts rising under a press: library z sign −1
    assert res.server_sign_z == -direction  # library (< 0 under a press) = sign · server
    assert detect_press(rep, c[:20], None, LAYOUT) is None  # noise is not a press


def test_calibration_from_check_positional_wiring():
    c, _ = idle_frames()
    rep = analyze_idle(c, np.arange(200) / 50.0, np.arange(200))
    cal = calibration_from_check(rep, None, "position")
    assert cal.layout.explicit_keys and cal.layout.sensor_keys["1"] == "thumb_tip"
    np.testing.assert_array_equal(cal.offset, rep.mean)
    assert cal.nominal and not cal.use_server
    assert np.flatnonzero(cal.masked).tolist() == [7, 40]  # the dead and the stuck taxel
    wiring = {str(i + 1): n for i, n in enumerate(LAYOUT.names)}  # another order, given by the user
    base = XelaCalibration.from_dict({"format": "copskin.xela_calibration/1", "server": {"sensor_keys": wiring}})
    kept = calibration_from_check(rep, None, "position", base)
    assert kept.layout.sensor_keys == wiring and kept.to_dict()["server"]["sensor_keys"] == wiring


def test_hw_check_on_a_real_shaped_server_writes_a_usable_calibration(real_servers, clients, tmp_path, capsys):
    from copskin.cli import main

    srv = real_servers(fmt="whole", rate=100.0, calibrated_sign=[1, 1, -1])
    out = tmp_path / "skin.yaml"
    timer = threading.Timer(2.5, srv.press, ("index_tip", 1400.0))  # after the 1 s idle window
    timer.start()
    try:
        code = main(["hw", "check", "--xela", srv.url, "--out", str(out), "--seconds", "1", "--press-timeout", "10"])
    finally:
        timer.cancel()
    text = " ".join(capsys.readouterr().out.split())
    assert code == 0, text
    for needle in ("rate", "whole", "XR23AHRCPP", "right", "305.", "index_tip pressed", "library z sign -1",
                   "server calibrated z sign -1", "calibration is ON", "all checks passed"):
        assert needle in text, needle
    cal = XelaCalibration.load(out)
    np.testing.assert_allclose(cal.offset, srv.idle, atol=6 * 3.0 / np.sqrt(50) + 0.5)
    assert np.all(cal.sign[:, 2] == -1) and list(cal.server_sign) == [1, 1, -1] and not cal.use_server
    assert cal.temp_ref is not None and 305.0 <= cal.temp_ref.min()
    srv.press(None)
    cl = clients(srv.url, calibration=cal, tare_on_connect=False)
    assert cl.wait_for(lambda s: s.accepted >= 3, 5.0)
    assert np.abs(cl.latest().forces_t).max() < 0.05  # the written offsets zero the idle hand


def test_hw_check_positional_server_and_problems(real_servers, tmp_path, capsys):
    from copskin.cli import main
    from copskin.hardware.recorder import read_recording
    from copskin.hardware.sources import ReplaySource

    srv = real_servers(fmt="module", rate=100.0)
    out, rec = tmp_path / "skin.yaml", tmp_path / "idle.h5"
    assert main(["hw", "check", "--xela", srv.url, "--out", str(out), "--seconds", "0.5", "--no-press",
                 "--record", str(rec)]) == 0
    r = read_recording(rec)
    assert r.rows >= 10 and np.all(np.diff(r["xela_seq"]) == 1) and np.all(np.diff(r["monotonic"]) > 0)
    assert np.abs(r["counts"][:, :, 2].astype(float) - srv.idle[:, 2]).max() < 30  # the idle level
    assert np.abs((r["time"] - r["xela_time"])).max() < 0.5  # arrival vs server time, same clock
    assert ReplaySource(rec).rate == pytest.approx(100.0, rel=0.5)
    assert "keyed by position" in " ".join(capsys.readouterr().out.split())
    cal = XelaCalibration.load(out)
    assert cal.layout.sensor_keys["1"] == "thumb_tip" and cal.layout.position_keys is None
    left = real_servers(fmt="whole", rate=100.0, hand="left")
    assert main(["hw", "check", "--xela", left.url, "--seconds", "0.5", "--no-press", "--wait", "1"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("copskin hw check: error: --xela") and "wrong_hand" in err and "left hand" in err


def test_hw_check_catches_a_press_that_arrives_on_the_wrong_module(real_servers, capsys):
    """Asked to press index_tip, the person does, but a miswired positional server reports it
    as another module: the check says so (exit 1)."""
    from copskin.cli import main

    order = list(LAYOUT.position_keys.values())
    i, j = order.index("index_tip"), order.index("middle_tip")
    order[i], order[j] = order[j], order[i]  # the server's positions of the two tips swapped
    srv = real_servers(fmt="module", rate=100.0, position_order=order)
    timer = threading.Timer(1.8, srv.press, ("index_tip", 1400.0))
    timer.start()
    try:
        code = main(["hw", "check", "--xela", srv.url, "--seconds", "0.5", "--press-timeout", "10",
                     "--press-module", "index_tip"])
    finally:
        timer.cancel()
    text = " ".join(capsys.readouterr().out.split())
    assert code == 1, text
    assert "middle_tip pressed" in text and "arrived as middle_tip" in text


def test_hw_check_says_when_the_hand_was_not_idle(real_servers, capsys):
    from copskin.cli import main

    srv = real_servers(fmt="whole", rate=100.0)
    timer = threading.Timer(0.6, srv.press, ("thumb_tip", 900.0))  # a touch during the idle window
    timer.start()
    try:
        code = main(["hw", "check", "--xela", srv.url, "--seconds", "1.5", "--no-press"])
    finally:
        timer.cancel()
    text = " ".join(capsys.readouterr().out.split())
    assert code == 1 and "not idle" in text and "thumb_tip/" in text
