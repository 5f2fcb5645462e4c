"""Actuator identification through the emulated world's hand (issue 18 bring-up, issue 16 item 4):
``sysid probe`` → ``sysid record --world emulator`` → ``sysid fit`` against the world's true servos.

The world's hand (``real.yaml``): kp ×0.85, kv ×1.3, damping ×1.5, friction loss ×2 on the
nominal model for the plan's gains (3.0 / 0.1), a 10 ms command delay, joints read 10 ms late
with 2 mrad noise. The fit models kp, kv and friction loss with the nominal damping (0.1), so
what it can recover of the viscous part is kv + damping (0.13 + 0.15 = 0.28).
"""

from dataclasses import replace

import numpy as np
import pytest

from copskin.hardware.playback import hand_world, play_plan, world_truth
from copskin.hardware.world import WorldHand
from copskin.hardware.world_config import WorldConfig, default_world_path

#: a short plan: one joint, a step and a ramp (2.5 s at 200 Hz), as the sysid tests' tiny recording
SHORT = dict(settle=0.3, step_hold=0.3, ramp_amplitude=0.2, ramp_rate=0.4, chirp_duration=1.5, chirp_f1=3.0,
             step_amplitude=0.2, chirp_amplitude=0.1)
J = 1  # index_1 in the canonical order


@pytest.fixture(scope="module")
def plan():
    from copskin.sysid.probes import make_plan
    from copskin.sysid.recording import SysidRecording

    return SysidRecording.from_plan(make_plan(joints="index_1", kinds=("step", "ramp"), kp=3.0, kv=0.1, **SHORT))


def _record(plan, cfg, trial=0):
    w = hand_world(cfg, plan.kp, plan.kv, plan.q_target[0], trial=trial)
    return play_plan(plan, WorldHand(w), w.clock, w.sleep)


@pytest.fixture(scope="module")
def real():
    return WorldConfig.load(default_world_path())


@pytest.fixture(scope="module")
def recording(plan, real):
    return _record(plan, real)


def test_world_truth_is_real_yaml_on_the_nominal_model(real):
    t = world_truth(real, 3.0, 0.1).per_joint()
    assert np.allclose(t["kp"], 2.55) and np.allclose(t["kv"], 0.13)
    assert np.allclose(t["damping"], 0.15) and np.allclose(t["frictionloss"], 0.02)
    with pytest.raises(ValueError, match="actuators.base"):
        world_truth(replace(real, actuators=replace(real.actuators, base="trial")), 3.0, 0.1)


def test_hand_world_has_no_stream_and_its_servos_are_the_truth(plan, real):
    from copskin.hardware.world import actuator_values

    w = hand_world(real, plan.kp, plan.kv, plan.q_target[0])
    v = actuator_values(w.model)
    assert np.allclose(v["kp"], 2.55) and np.allclose(v["frictionloss"], 0.02)
    assert w.skin is None
    with pytest.raises(RuntimeError, match="hand-only"):
        w.connect(lambda url, clock: None)


def test_playback_records_the_plan_late_and_noisy(plan, real, recording):
    """Rows on the plan's clock, targets as planned; the readings 2 mrad noisy (the fit's noise
    floor sees it) and 10 ms old: with a noiseless world the reading at t_i is q(t_i - 10 ms)."""
    from copskin.sysid.identify import noise_floor

    rec = recording
    assert np.allclose(rec.time, plan.time) and np.array_equal(rec.q_target, plan.q_target)
    assert rec.segments == plan.segments and rec.kp == 3.0
    assert abs(noise_floor(rec.q[:, [J]]) - 2e-3) < 0.3e-3
    quiet = replace(real, joints=replace(real.joints, noise_rad=0.0))
    late = _record(plan, quiet)
    now = _record(plan, replace(quiet, joints=replace(quiet.joints, delay_s=0.0)))
    assert np.allclose(late.q[2:], now.q[:-2], atol=1e-12)  # 10 ms = two 5 ms rows
    with pytest.raises(ValueError, match="plan"):
        w = hand_world(real, plan.kp, plan.kv, plan.q_target[0])
        play_plan(rec, WorldHand(w), w.clock, w.sleep)


def test_fit_recovers_the_world_servos_with_the_delay(recording):
    """Told the 20 ms latency, lsq reaches the noise floor and recovers kp within 3 %: over ten
    noise draws (world trials 0-9) of this recording the kp error stayed within 1.5 %
    (docs/world.md), and the nominal model is 17.6 % off (3.0 against 2.55). kv + damping
    within 3 % (ten draws: within 1.1 %; nominal 0.2 against 0.28, -29 %)."""
    from copskin.sysid.identify import fit

    res = fit(recording, method="lsq", budget=40, threads=2, command_delay=0.02)
    kp, kv, fl = res.values()[0]
    assert abs(kp / 2.55 - 1) < 0.03, kp
    assert abs((kv + 0.1) / 0.28 - 1) < 0.03, kv
    assert res.rms_after_mrad < 1.5 * res.noise_mrad and not res.rejections()


def test_delay_fit_finds_command_delay_plus_joint_latency(plan, real, recording):
    """The fit's delay is everything between a recorded target and the recorded reading of its
    effect: 10 ms command delay + 10 ms joint latency = 20 ms; without the joint latency, 10 ms.
    Without any delay in the model the fit is rejected (residual far above the noise)."""
    from copskin.sysid.identify import fit, fit_with_delay

    grid = [0.0, 0.005, 0.010, 0.015, 0.020, 0.025]
    res = fit_with_delay(recording, method="lsq", budget=30, threads=2, delays=grid)
    assert res.config.command_delay == pytest.approx(0.020)
    assert not res.rejections()
    prompt = _record(plan, replace(real, joints=replace(real.joints, delay_s=0.0)))
    res = fit_with_delay(prompt, method="lsq", budget=30, threads=2, delays=grid)
    assert res.config.command_delay == pytest.approx(0.010)
    blind = fit(recording, method="lsq", budget=30, threads=2)
    assert blind.rms_after_mrad > 1.5 * blind.noise_mrad
    assert blind.rejections() and "--fit-delay" in blind.rejections()[0]


def test_cli_record_fit_and_the_task_file(tmp_path, plan):
    """``sysid record --world emulator`` → ``fit`` without the delay: rejected (exit 3, nominal
    kept, the tasks skip the file); with ``--fit-delay``: accepted and the task's lookup uses it."""
    import yaml

    from copskin.cli import main
    from copskin.sysid.actuators import dynamics_for_gains, load_actuators
    from copskin.sysid.recording import read_recording, write_plan
    from copskin.sysid.probes import make_plan

    p, rec, out = tmp_path / "plan.h5", tmp_path / "rec.h5", tmp_path / "act.yaml"
    write_plan(p, make_plan(joints="index_1", kinds=("step", "ramp"), kp=3.0, kv=0.1, **SHORT))
    assert main(["sysid", "record", str(p), "--world", "emulator", "--out", str(rec)]) == 0
    r = read_recording(rec)
    assert r.attrs["world"] == "emulator" and yaml.safe_load(str(r.attrs["world_config"]))["name"] == "real"
    truth = load_actuators(tmp_path / "rec.truth.yaml")
    assert np.allclose(truth.dynamics.per_joint()["kp"], 2.55)
    assert main(["sysid", "fit", str(rec), "--out", str(out), "--budget", "30", "--threads", "2"]) == 3
    bad = load_actuators(out)
    assert bad.fit["status"] == "rejected" and bad.fit["rejected"]
    assert np.allclose(bad.dynamics.per_joint()["kp"], 3.0)  # nominal kept
    with pytest.warns(UserWarning, match="rejected"):
        assert dynamics_for_gains(3.0, 0.1, paths=[out])[1] is None
    assert main(["sysid", "fit", str(rec), "--out", str(out), "--budget", "30", "--threads", "2",
                 "--fit-delay", "0.025", "--truth", str(tmp_path / "rec.truth.yaml")]) == 0
    good = load_actuators(out)
    assert good.fit["status"] == "accepted" and good.fit["command_delay_s"] == pytest.approx(0.02)
    dyn, src = dynamics_for_gains(3.0, 0.1, paths=[out])
    assert src == out and abs(dyn.per_joint()["kp"][J] / 2.55 - 1) < 0.03
    assert main(["sysid", "record", str(rec), "--world", "emulator", "--out", str(tmp_path / "x.h5")]) == 2
