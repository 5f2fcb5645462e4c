"""The emulated "real" world: its config file, its gap, and the paper's balance protocol run
through the deployment stack (XELA WebSocket, client, calibration, CoP, policy, safety)."""

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest
import torch

from copskin.hardware.world_config import WorldConfig, default_world_path

ROOT = Path(__file__).resolve().parents[2]
COP = ROOT / "policies" / "balance" / "cop"


# ---- real.yaml ---------------------------------------------------------------------------------
def test_world_config_round_trip_and_the_shipped_default(tmp_path):
    for cfg in (WorldConfig(), WorldConfig.ideal()):
        cfg.save(tmp_path / "w.yaml")
        back = WorldConfig.load(tmp_path / "w.yaml")
        assert back == cfg and back.to_dict() == cfg.to_dict()
    shipped = WorldConfig.load(default_world_path())
    assert shipped == WorldConfig()  # the commented file says what the defaults say
    assert shipped.skin.response == "elastic" and shipped.actuators.kp_scale != 1.0
    # a partial file: the rest takes the defaults
    (tmp_path / "p.yaml").write_text("format: copskin.world/1\nname: warm\nskin: {temp_rise_k: 5.0}\n")
    p = WorldConfig.load(tmp_path / "p.yaml")
    assert p.name == "warm" and p.skin.temp_rise_k == 5.0 and p.stream == WorldConfig().stream


@pytest.mark.parametrize("text, match", [
    ("format: copskin.world/1\nskin: {gian_spread: 0.1}\n", r"skin: unknown field\(s\) \['gian_spread'\]"),
    ("format: copskin.world/1\nbogus: 1\n", r"unknown field\(s\) \['bogus'\]"),
    ("format: copskin.world/2\n", r"format: expected 'copskin.world/1'"),
    ("format: copskin.world/1\nstream: {rate_hz: 100, jitter_s: 0.02}\n", r"stream.jitter_s: expected a number >= 0"
                                                                          r" and < 0.01"),
    ("format: copskin.world/1\nskin: {noise_counts: -1}\n", r"skin.noise_counts: expected a number >= 0"),
    ("format: copskin.world/1\nskin: {response: hertz}\n", r"skin.response: expected one of \('elastic', 'mapping'\)"),
    ("format: copskin.world/1\nactuators: {base: measured}\n", r"actuators.base: expected 'nominal' or 'trial'"),
    ("format: copskin.world/1\nactuators: {kp_scale: 0}\n", r"actuators.kp_scale: expected a number > 0"),
    ("format: copskin.world/1\nskin: [1, 2]\n", r"skin: expected a mapping"),
])
def test_world_config_refuses_bad_files_naming_the_key(tmp_path, text, match):
    (tmp_path / "w.yaml").write_text(text)
    with pytest.raises(ValueError, match=match):
        WorldConfig.load(tmp_path / "w.yaml")


def test_cli_names_the_bad_world_config_key(tmp_path, capsys):
    pytest.importorskip("mujoco")
    from copskin.cli import main

    (tmp_path / "w.yaml").write_text("format: copskin.world/1\njoints: {delay_s: -0.1}\n")
    assert main(["eval", str(COP), "--world", "emulator", "--world-config", str(tmp_path / "w.yaml")]) == 2
    err = capsys.readouterr().err
    assert "--world-config" in err and "joints.delay_s: expected a number >= 0" in err


# ---- the skin's gap ------------------------------------------------------------------------------
def _contact(force, point, normal, modules=("index_tip",)):
    from copskin.sim.contact import SimContact

    M = len(modules)
    f = np.zeros((M, 3)); p = np.zeros((M, 3)); n = np.zeros((M, 3))
    f[0], p[0], n[0] = force, point, normal
    act = np.zeros(M, bool); act[0] = True
    return SimContact(force=f, point=p, normal=n, active=act, force_w=f, point_w=p, found=act.astype(float))


def test_skin_gap_gains_rotations_dead_taxels_and_drift():
    from copskin.hardware.world import WorldSkin
    from copskin.tactile.cop import sensor_to_taxel
    from copskin.tactile.xela import allegro_right

    cfg = WorldConfig()
    cfg.skin.noise_counts, cfg.skin.dead_fraction = 0.0, 0.05
    skin = WorldSkin(cfg, ["index_tip"])
    tip = allegro_right()["index_tip"]
    sl = skin.layout.slice("index_tip")
    k = 12
    f = skin.forces(_contact(tip.normals_np[k], tip.positions_np[k], tip.normals_np[k]))  # 1 N press
    assert f.shape == (368, 3) and np.abs(f[:sl.start]).max() == 0  # only the pressed module
    # elastic response, press-calibrated: the pressed taxel carries ~1 N, neighbours less, total > 1 N
    assert np.linalg.norm(f[sl][k]) == pytest.approx(1.0, rel=0.35)
    assert np.linalg.norm(f[sl], axis=1).argmax() == k and np.linalg.norm(f[sl], axis=1).sum() > 1.5
    truth = skin.truth
    c0 = skin.counts(np.zeros((368, 3)), 0.0).astype(float)
    c1 = skin.counts(f, 0.0).astype(float)
    # counts move by sign · gain · (R_iᵀ f_S) with the skin's own (not nominal) gains and rotations
    f_t = sensor_to_taxel(torch.from_numpy(f), torch.from_numpy(truth.rotations)).numpy()
    live = ~skin.dead
    np.testing.assert_allclose((c1 - c0)[live], (truth.sign * truth.gain * f_t)[live], atol=1.01)
    assert not np.allclose(truth.gain, 700.0) and np.ptp(truth.gain) > 100
    assert truth.offset[:, 2].mean() == pytest.approx(32768 + 3800, abs=150)
    # dead taxels read 0 on every axis, whatever the force
    assert skin.dead.sum() > 5 and np.all(c1[skin.dead] == 0) and truth.masked.tolist() == skin.dead.tolist()
    # temperature drift: zero force, T(60 s) - T(0) = 2 (1 - 1/e) K, counts move by coeff · ΔT
    dT = cfg.skin.temperature(60.0) - cfg.skin.temperature(0.0)
    assert dT == pytest.approx(2.0 * (1 - np.exp(-1)))
    c60 = skin.counts(np.zeros((368, 3)), 60.0).astype(float)
    np.testing.assert_allclose((c60 - c0)[live], (truth.temp_coeff * dT)[live], atol=1.01)
    assert np.abs(truth.temp_coeff).max() > 5.0


def test_ideal_skin_is_the_simulators_mapping_at_nominal_gain():
    from copskin.hardware.world import WorldSkin
    from copskin.tactile.cop import CoPModel
    from copskin.tactile.xela import allegro_right

    skin = WorldSkin(WorldConfig.ideal(), ["index_tip"])
    tip = allegro_right()["index_tip"]
    force, point = np.array([0.1, 0.0, -1.0]), tip.positions_np[12]
    f = skin.forces(_contact(force, point, tip.normals_np[12]))
    ref = CoPModel(tip, learnable=False).cop_to_taxels(torch.tensor(force), torch.tensor(point)).detach().numpy()
    np.testing.assert_allclose(f[skin.layout.slice("index_tip")], ref, atol=1e-12)
    c = skin.counts(f, 5.0).astype(float)
    np.testing.assert_allclose(c[skin.layout.slice("ring_tip")], 32768.0)  # no offset spread, no drift
    assert skin.truth.nominal


# ---- the world and the protocol --------------------------------------------------------------
class _Zero:
    """A policy that never moves: the hand holds its support pose."""

    def act(self, obs):
        return np.zeros(16)

    def reset(self, dones=None):
        pass

    def __call__(self, obs):
        return torch.zeros(obs["actor"].shape[0], 16)


@pytest.fixture(scope="module")
def balance_task():
    pytest.importorskip("mujoco")
    from copskin.rl.config import RunConfig
    from copskin.rl.protocol import EVAL_SEED_OFFSET
    from copskin.rl.runner import base_env, make_env

    cfg = RunConfig.load(COP / "run.yaml")
    return base_env(make_env(cfg, seed_offset=EVAL_SEED_OFFSET, num_envs=2, ball="tennis"))


def test_world_delays_the_stream_and_the_joints(balance_task):
    from copskin.hardware.world import EmulatedWorld
    from copskin.hardware.xela import XelaClient

    task = balance_task
    cfg = WorldConfig.ideal()
    cfg.stream.delay_s, cfg.joints.delay_s, cfg.actuators.command_delay_s = 0.1, 0.05, 0.03
    model, data = task.render_data(0)
    w = EmulatedWorld(model, data, cfg, ["index_tip", "middle_tip", "ring_tip", "thumb_tip"], task.targets[0].numpy())
    client = w.connect(lambda url, clock: XelaClient(url, calibration=w.skin.truth, tare_on_connect=False, clock=clock))
    try:
        w.start()
        w.advance_to(0.5)
        assert w.frames == 1 + 50 + 11  # frames k = -11 .. 50 at k / 100 s: the stream ran before t = 0
        frame = client.latest()
        assert frame.arrival == pytest.approx(0.5) and client.age() == pytest.approx(0.0)
        # the frame shows the skin of t = 0.4: its taxel forces are the record of 0.4
        rec = w._lookup(w._c_hist, 0.4)
        expect = w.skin.forces(rec)
        got = np.concatenate([frame.module(m) for m in w.layout.names])
        np.testing.assert_allclose(got, expect, atol=2.0 / 700)  # rounding to counts
        assert np.abs(expect).max() > 0.01  # the plate rests on the tips by then
        q_read, _ = w.read_joints()
        np.testing.assert_allclose(q_read, w._lookup(w._q_hist, 0.45)[1])
        # a command at 0.5 s drives the servos from the step that starts at 0.53 s
        target = task.targets[0].numpy() + 0.01
        w.command(target)
        w.advance_to(0.53)
        assert not np.allclose(data.ctrl[w._act], target)
        w.advance_to(0.54)
        np.testing.assert_allclose(data.ctrl[w._act], target)
    finally:
        client.stop()
        w.close()


def test_ideal_world_zero_action_gives_the_simulators_time_to_fall():
    """The metric and the physics are the simulator's: with no gap, a policy that never moves
    (no initial joint offsets, so the safety layer's torque band never binds) falls at the
    same control step in both, and a trial that outlives the cap scores the cap."""
    pytest.importorskip("mujoco")
    pytest.importorskip("onnxruntime")
    from copskin.hardware.world_eval import evaluate_in_world
    from copskin.rl.config import RunConfig
    from copskin.rl.protocol import EVAL_SEED_OFFSET, rollout
    from copskin.rl.runner import make_env

    over = {"randomization.joint_offset": 0.0, "eval_cap_s": 1.9}
    cfg = RunConfig.load(COP / "run.yaml")
    sim = rollout(_Zero(), make_env(cfg, seed_offset=EVAL_SEED_OFFSET, num_envs=10, ball="tennis", **over))
    res = evaluate_in_world(COP, WorldConfig.ideal(), trials=3, write=False, conditions=["tennis"], policy=_Zero(),
                            overrides=over)
    w = res["trials"]["tennis"]
    assert w["time_s"] == pytest.approx(sim["time_s"][:3].tolist(), abs=1e-9)
    assert w["terminated"] == sim["terminated"][:3].tolist()
    # one trial outlives the cap and scores it, the others fell (seeds of the shipped eval)
    assert w["time_out"] == [True, False, False] and w["time_s"][0] == pytest.approx(1.9) and max(w["time_s"][1:]) < 1.9
    row = res["rows"][0]
    assert row["time_to_fall_mean"] == pytest.approx(np.mean(w["time_s"]))
    assert all(d["safety"]["torque_limited"] == 0 and d["holds"] == 0 for d in res["details"]["tennis"])


def test_emulator_eval_of_the_shipped_cop_policy_end_to_end(tmp_path):
    """`copskin eval DIR --world emulator`: one short trial of the shipped cop policy through
    the default real world; the simulator's score is read, never rewritten."""
    pytest.importorskip("mujoco")
    pytest.importorskip("onnxruntime")
    from copskin.cli import main

    shipped = (COP / "eval" / "results.json").read_bytes()
    assert main(["eval", str(COP), "--world", "emulator", "--trials", "1", "--ball", "tennis",
                 "--set", "eval_cap_s=2.0", "--out", str(tmp_path)]) == 0
    assert hashlib.sha256((COP / "eval" / "results.json").read_bytes()).digest() == hashlib.sha256(shipped).digest()
    res = json.loads((tmp_path / "world_real_refined_surface.json").read_text())  # the deploy default estimator
    (t,), = [res["trials"]["tennis"]["time_s"]]
    assert 0.05 <= t <= 2.0 and abs(t / 0.05 - round(t / 0.05)) < 1e-9  # a control boundary, capped at 2 s
    assert res["trials"]["tennis"]["terminated"] == [t < 2.0]
    d = res["details"]["tennis"][0]
    # the stream ran at 100 Hz through the WebSocket: tare window + the trial's frames
    assert d["frames"] >= 100 + int(t * 100) and d["gate_noise_mN"] > 3.0  # the real skin's noise, from the tare
    assert res["calibration"] == "truth" and res["world"]["skin"]["response"] == "elastic"
    sim = json.loads(shipped)
    assert res["sim"]["paired_rows"][0]["time_to_fall_mean"] == pytest.approx(sim["trials"]["tennis"]["time_s"][0])
    assert res["sim"]["rows"][0]["time_to_fall_mean"] == pytest.approx(np.mean(sim["trials"]["tennis"]["time_s"]))
    md = (tmp_path / "world_real_refined_surface.md").read_text()
    assert "| cop | tennis |" in md and "simulator (paired)" in md


def test_hw_check_on_the_worlds_skin_finds_its_dead_taxels_and_offsets(servers, tmp_path, capsys):
    """Bring-up on the emulated world: `copskin hw check` against the world's idle skin writes
    a calibration whose offsets are the skin's true idle counts and whose masked taxels are
    exactly the world's dead ones (the file `--world-calibration` then takes)."""
    from copskin.cli import main
    from copskin.hardware.calibration import XelaCalibration
    from copskin.hardware.sources import ResponseSource, StaticForces
    from copskin.hardware.world import world_response

    response = world_response(WorldConfig())
    srv = servers(ResponseSource(StaticForces(), response, rate=100.0))
    out = tmp_path / "skin.yaml"
    assert main(["hw", "check", "--xela", srv.url, "--out", str(out), "--seconds", "1", "--no-press"]) == 1
    assert "dead" in capsys.readouterr().out  # the dead taxels are the problem it reports
    cal = XelaCalibration.load(out)
    truth = response.truth
    assert response.dead.sum() >= 3 and cal.masked.tolist() == response.dead.tolist()
    live = ~response.dead
    # idle means over the window (>= 50 frames of 3.5-count noise even on a loaded machine):
    # within 2.5 counts (~3.5 mN) of the true offsets, z included (~36 600, not 32 768)
    assert np.abs(cal.offset[live] - truth.offset[live]).max() < 2.5
    assert np.abs(truth.offset[live] - 32768).max() > 1000  # far from nominal: the check measured them


def test_surface_normal_observation_projects_on_the_sensing_surface():
    """``cop_normal="surface"``: the normal-only CoP force lies along the simulator's surface
    normal at the estimated point (pad_normals), not along the estimator's n_cop."""
    from copskin.hardware.policy import ObservationBuilder, load_sidecar
    from copskin.robot.pads import pad_normals
    from copskin.tactile.xela import allegro_right

    side = load_sidecar(COP / "policy.onnx")
    tip = allegro_right()["index_tip"]
    forces = {m: np.zeros((30, 3)) for m in side["observation"]["modules"]}
    forces["index_tip"][[9, 15, 16]] = 0.5 * tip.normals_np[[9, 15, 16]]  # a press on the curved tip end
    est = ObservationBuilder(side, contact_gate=False, cop_method="paper", cop_normal="estimate").contact(forces)[:6]
    surf = ObservationBuilder(side, contact_gate=False, cop_normal="surface", cop_method="refined").contact(forces)[:6]
    n = pad_normals("tip", surf[3:6])
    f = surf[:3]
    assert np.linalg.norm(f) > 0.3
    np.testing.assert_allclose(f / np.linalg.norm(f), n, atol=1e-9)  # along the surface normal, inward
    cos = est[:3] @ f / np.linalg.norm(est[:3]) / np.linalg.norm(f)
    assert cos < 0.999  # the estimator's normal is another direction there
    with pytest.raises(ValueError, match="cop_normal: expected one of"):
        ObservationBuilder(side, cop_normal="sim")
