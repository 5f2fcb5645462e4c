import mujoco
import numpy as np
import pytest

from copskin.robot.dynamics import HandDynamics
from copskin.robot.hand_data import JOINT_NAMES
from copskin.sysid.replay import Replay, hand_model, zoh_controls
from copskin.sysid.simulate import simulate_recording


def test_zoh_controls_hold_the_last_target():
    t = np.array([0.0, 0.01, 0.025])
    x = np.arange(3.0)[:, None] * np.ones((1, 16))
    u = zoh_controls(t, x, 0.0, 6, 0.005)
    assert u[:, 0].tolist() == [0, 0, 1, 1, 1, 2]
    u = zoh_controls(t, x, 0.0, 6, 0.005, delay=0.005)
    assert u[:, 0].tolist() == [0, 0, 0, 1, 1, 1]


def test_replay_agrees_with_an_mj_step_loop(short_plan, hidden):
    """The batched, threaded rollout against a plain MjData loop with the same dynamics."""
    rec = simulate_recording(short_plan, hidden, noise=0.0)
    other = HandDynamics(kp=2.5, kv=0.12, frictionloss=0.02)
    with Replay(rec, threads=2) as rp:
        sim = rp.simulate([hidden, other])
        assert rp.rollouts == 2
    assert np.abs(sim[0] - rec.q).max() < 1e-12  # the recording's own parameters reproduce it
    model = hand_model(None, other)
    data = mujoco.MjData(model)
    qadr = model.jnt_qposadr[[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in JOINT_NAMES]]
    data.qpos[qadr] = rec.q[0]
    mujoco.mj_forward(model, data)
    h, out = model.opt.timestep, [data.qpos[qadr].copy()]
    for k in range(len(rec.time) - 1):
        data.ctrl[:] = rec.q_target[np.searchsorted(rec.time, k * h + 1e-9, side="right") - 1]
        mujoco.mj_step(model, data)
        out.append(data.qpos[qadr].copy())
    assert np.abs(np.array(out) - sim[1]).max() < 1e-9
    assert np.abs(sim[1] - rec.q).max() > 1e-3  # other parameters move differently


def test_segments_mode_covers_probe_bodies(noisy_recording, hidden):
    with Replay(noisy_recording, mode="segments") as rp:
        sim = rp.simulate([hidden])
    body = np.zeros(len(noisy_recording.time), bool)
    for s in noisy_recording.segments:
        body |= (noisy_recording.time >= s.body_start - 1e-9) & (noisy_recording.time < s.end - 1e-9)
    assert np.array_equal(rp.covered, body) and np.isfinite(sim[0, body]).all() and np.isnan(sim[0, ~body]).all()
    # from estimated initial states the replay stays within a few noise levels of the record
    assert np.sqrt(np.mean((sim[0, body] - noisy_recording.q[body]) ** 2)) < 2e-3


def test_replay_rejects_bad_input(short_plan, noisy_recording):
    from copskin.sysid.recording import SysidRecording

    with pytest.raises(ValueError, match="plan"):
        Replay(SysidRecording.from_plan(short_plan))
    with pytest.raises(ValueError, match="mode"):
        Replay(noisy_recording, mode="chunks")
    with pytest.raises(ValueError, match="command_delay"):
        Replay(noisy_recording, command_delay=-1)
