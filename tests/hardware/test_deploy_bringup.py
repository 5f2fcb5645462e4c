"""``copskin deploy`` against a server with real message shapes (realserver.py) and the ideal
hand: tare at rest on connect, refusal when not at rest, what arrived when nothing valid did,
the derived watchdog age on a 5 Hz stream, the fail-safe stop on a stall, and recordings that
replay through the emulator."""

import threading
import time

import numpy as np
import pytest
import torch

torch.set_num_threads(1)


def _deploy(exported, url, *extra):
    from copskin.cli import main

    return main(["deploy", "--policy", str(exported / "policy.onnx"), "--hand", "ideal", "--xela", url, *extra])


def _force_entries(exported):
    from copskin.hardware.deploy import ObservationBuilder, load_sidecar

    names = ObservationBuilder(load_sidecar(exported / "policy.onnx")).layout
    return [i for i, n in enumerate(names) if n.split("/")[-1] in ("fx", "fy", "fz")]


def test_deploy_tares_an_idle_real_hand(exported, real_servers, tmp_path, capsys, quick_rate):
    """Idle z counts near 36 600: without a tare the policy sees a press of several newtons on
    every fingertip with nothing touching; with the default tare on connect it sees ~0."""
    from copskin.hardware.recorder import read_recording

    srv = real_servers(fmt="whole", rate=100.0)
    fidx = _force_entries(exported)
    assert _deploy(exported, srv.url, "--steps", "8", "--record", str(tmp_path / "tared.h5")) == 0
    out = capsys.readouterr().out
    assert "tared at rest" in out and "contact gate: idle noise 4." in out  # 3 counts / 700 = 4.3 mN
    assert _deploy(exported, srv.url, "--steps", "8", "--no-tare", "--record", str(tmp_path / "raw.h5")) == 0
    tared = read_recording(tmp_path / "tared.h5")["obs"][:, fidx]
    raw = read_recording(tmp_path / "raw.h5")["obs"][:, fidx]
    per_tip = np.linalg.norm(raw.reshape(len(raw), -1, 3), axis=-1)
    # phantom touch: 30 taxels × ≈ 5.5 N, the normal part of their estimated CoP (6.8-8.7 N with the
    # default refined estimator on the surface normal; > 10 N with the paper's)
    assert per_tip.min() > 5.0
    assert np.abs(tared).max() < 0.1


def test_deploy_refuses_to_start_when_not_at_rest(exported, real_servers, capsys, quick_rate):
    from copskin.cli.deploy import EXIT_NOT_READY

    srv = real_servers(fmt="whole", rate=100.0, noise=200.0)  # the skin moves by ~1000 counts
    assert _deploy(exported, srv.url, "--steps", "5") == EXIT_NOT_READY
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("copskin deploy: error: --xela ws://")  # the project's error style
    assert "tare refused: not at rest" in err[0] and "max_spread 150" in err[0]


def test_deploy_says_what_arrived_when_nothing_valid_did(exported, real_servers, capsys, monkeypatch):
    from copskin.cli import deploy
    from copskin.cli.deploy import EXIT_NOT_READY

    first_frame = deploy.first_frame  # deploy waits 10 s for a valid frame; 2 s see ~200 rejected ones
    monkeypatch.setattr(deploy, "first_frame", lambda client, timeout=10.0: first_frame(client, min(timeout, 2.0)))
    srv = real_servers(fmt="whole", rate=100.0, hand="left")
    assert _deploy(exported, srv.url, "--steps", "5") == EXIT_NOT_READY
    err = capsys.readouterr().err
    assert "no valid frame" in err and "rejected as wrong_hand" in err and "XR23AHLCPP" in err


def test_deploy_on_a_5hz_server_does_not_hold(exported, real_servers, tmp_path, capsys):
    """max age derived from the measured rate (2.5 periods ≈ 0.5 s): the 20 Hz loop does not
    hold between frames (a fixed 0.1 s held about half the ticks)."""
    from copskin.hardware.recorder import read_recording

    srv = real_servers(fmt="whole", rate=5.0)
    assert _deploy(exported, srv.url, "--steps", "20", "--record", str(tmp_path / "slow.h5")) == 0
    held = read_recording(tmp_path / "slow.h5")["held"]
    assert held.sum() == 0
    assert "2.5 periods" in capsys.readouterr().out
    # the old fixed default: a frame is 0–0.2 s old at a tick, so about half the ticks hold
    assert _deploy(exported, srv.url, "--steps", "40", "--max-age", "0.1", "--record", str(tmp_path / "f.h5")) == 0
    assert read_recording(tmp_path / "f.h5")["held"].mean() > 0.25


def test_deploy_stops_the_hand_and_exits_nonzero_on_a_stall(exported, real_servers, capsys, quick_rate):
    from copskin.cli.deploy import EXIT_ABORTED

    srv = real_servers(fmt="whole", rate=100.0)
    timer = threading.Timer(4.0, srv.stall)  # after start-up (rate 0.3 s + tare 1 s)
    timer.start()
    t0 = time.monotonic()
    try:
        code = _deploy(exported, srv.url, "--steps", "2000", "--max-hold", "6")
    finally:
        timer.cancel()
    assert code == EXIT_ABORTED and time.monotonic() - t0 < 30  # 2000 ticks would take 100 s
    out = " ".join(capsys.readouterr().out.split())
    assert "stopped the hand" in out and "7 consecutive ticks" in out


def test_run_loop_holds_then_aborts_after_max_holds(exported):
    from copskin.hardware.deploy import Policy, load_sidecar, run_loop
    from copskin.hardware.hand import IdealHand, SafetyConfig, SafetyLayer

    class NoFrames:
        def latest(self):
            return None

    side = load_sidecar(exported / "policy.onnx")
    hand = IdealHand()
    q0 = hand.read().q.copy()
    stats = run_loop(Policy(exported / "policy.onnx"), side, NoFrames(), hand, SafetyLayer(SafetyConfig(max_age=0.1)),
                     steps=50, max_holds=3)
    assert stats.steps == 4 and stats.holds == 4 and "4 consecutive" in stats.aborted
    assert hand.commands == 5  # every tick, plus the held target once more at the stop
    np.testing.assert_allclose(hand.target, q0, atol=1e-9)
    with pytest.raises(ValueError, match="max_holds"):
        run_loop(Policy(exported / "policy.onnx"), side, NoFrames(), hand, SafetyLayer(), steps=1, max_holds=-1)


def test_deploy_recording_replays_and_lines_up_with_server_time(exported, real_servers, tmp_path, quick_rate):
    from copskin.hardware.recorder import read_recording
    from copskin.hardware.sources import ReplaySource

    srv = real_servers(fmt="whole", rate=100.0)
    path = tmp_path / "run.h5"
    t0 = time.time()
    assert _deploy(exported, srv.url, "--steps", "10", "--record", str(path)) == 0
    t1 = time.time()
    r = read_recording(path)
    assert r.rows == 10
    assert np.all((r["time"] >= t0) & (r["time"] <= t1))
    assert np.all(np.diff(r["monotonic"]) > 0) and abs(np.ptp(r["monotonic"]) - np.ptp(r["time"])) < 0.05
    lag = r["time"] - r["xela_time"]  # same machine clock: frame age at the tick, ≥ 0 and small
    assert np.all(lag >= -1e-3) and np.all(lag < 0.5)
    assert np.all(np.diff(r["xela_seq"]) >= 0) and r["xela_seq"].min() > 0
    assert np.all(np.abs(r["counts"][:, :, 2].astype(float) - srv.idle[:, 2]).max(axis=1) < 30)
    np.testing.assert_allclose(r["temp"], 305.0, atol=0.07)
    rep = ReplaySource(path)
    for k in (0, 9):
        np.testing.assert_array_equal(rep.frame(k, 0.0)[0], r["counts"][k])
    assert 10 < rep.rate < 30  # the tick rate (20 Hz)


def test_sigusr1_retares_while_running(exported, real_servers, quick_rate):
    """kill -USR1 during a run re-tares: the offsets follow the idle level the server moved to."""
    import os
    import signal as sig

    from copskin.cli import deploy as dep

    srv = real_servers(fmt="whole", rate=100.0)
    seen = {}
    real_run_loop = dep.run_loop

    def spy(policy, side, client, *a, **kw):
        seen["client"] = client
        srv.idle[:, 2] += 500.0  # the skin's idle level drifts after start-up

        def later():
            time.sleep(0.3)
            seen["before"] = client.decoder.offset[:, 2].mean()
            os.kill(os.getpid(), sig.SIGUSR1)

        threading.Thread(target=later, daemon=True).start()
        return real_run_loop(policy, side, client, *a, **kw)

    dep.run_loop = spy
    try:
        assert _deploy(exported, srv.url, "--steps", "60", "--tare-seconds", "0.3") == 0
    finally:
        dep.run_loop = real_run_loop
    after = seen["client"].decoder.offset[:, 2].mean()
    assert abs(seen["before"] - (srv.idle[:, 2].mean() - 500.0)) < 5
    assert abs(after - srv.idle[:, 2].mean()) < 5
