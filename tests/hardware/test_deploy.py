"""The deployment loop: an exported (briefly trained) balance policy drives the emulated hand
from emulated XELA frames, with the training observation layout."""

import numpy as np
import pytest
import torch

pytest.importorskip("mujoco")
pytest.importorskip("rsl_rl")
pytest.importorskip("onnxruntime")

torch.set_num_threads(1)


def test_observation_layout_matches_training(exported):
    from copskin.hardware.deploy import ObservationBuilder, load_sidecar

    side = load_sidecar(exported / "policy.onnx")
    b = ObservationBuilder(side, cop_method="paper", cop_normal="estimate")
    assert b.layout == side["observation"]["layout"] and b.dim == 16 + 16 + 24
    # a 1 N press along the normal of index_tip taxel 12 shows up in its cop entries (the paper's
    # estimator puts a one-taxel press exactly at that taxel)
    from copskin.tactile.xela import allegro_right
    tip = allegro_right()["index_tip"]
    forces = {m: np.zeros((30, 3)) for m in b.modules}
    forces["index_tip"][12] = tip.normals_np[12]
    obs = b.build(np.zeros(16), np.zeros(16), forces)
    k = b.layout.index("index_tip/px")
    np.testing.assert_allclose(obs[k:k + 3], tip.positions_np[12], atol=1e-6)
    f = b.layout.index("index_tip/fx")
    assert np.linalg.norm(obs[f:f + 3]) == pytest.approx(1.0, rel=1e-3)
    m = b.layout.index("middle_tip/fx")
    assert np.abs(obs[m:m + 6]).max() == 0  # an untouched module reads zeros
    bad = dict(side, observation=dict(side["observation"], layout=side["observation"]["layout"][:-1] + ["x"]))
    with pytest.raises(ValueError, match="layout"):
        ObservationBuilder(bad)


def test_taxel_mask_drops_that_fraction_of_the_readings_each_tick(exported):
    """``taxel_mask=0.4``: 12 of a tip's 30 taxels read zero each tick, a fresh subset each
    time (the paper's masked test on hardware). A press on one taxel vanishes from the
    observation on ≈ 40 % of the ticks; the same seed repeats the sequence, another does not."""
    from copskin.hardware.deploy import ObservationBuilder, load_sidecar
    from copskin.tactile.xela import allegro_right

    side = load_sidecar(exported / "policy.onnx")
    tip = allegro_right()["index_tip"]
    one = {m: np.zeros((30, 3)) for m in side["observation"]["modules"]}
    one["index_tip"][12] = tip.normals_np[12]
    kw = dict(contact_gate=False, cop_method="paper", cop_normal="estimate")
    k = ObservationBuilder(side, **kw).layout.index("index_tip/fx") - 32

    def seen(seed, ticks=300):
        b = ObservationBuilder(side, taxel_mask=0.4, mask_seed=seed, **kw)
        return np.array([np.abs(b.contact(one)[k:k + 3]).max() > 0 for _ in range(ticks)])

    s0 = seen(0)
    assert abs((~s0).mean() - 12 / 30) < 0.07, (~s0).mean()
    assert np.array_equal(s0, seen(0)) and not np.array_equal(s0, seen(1))
    plain = ObservationBuilder(side, **kw)
    assert all(np.abs(plain.contact(one)[k:k + 3]).max() > 0 for _ in range(20))
    for bad in (-0.1, 1.5, "0.4"):
        with pytest.raises(ValueError, match="taxel_mask: expected a fraction in"):
            ObservationBuilder(side, taxel_mask=bad)


def test_default_deploy_observation_is_the_simulators_contact(exported):
    """The deploy default (refined estimator, force projected on the sensing surface's normal)
    reproduces the simulator's contact observation of a press at the tip's end — where the
    balance plate rests, 1.9 mm beyond the last taxel row — and the paper's estimator does not
    (docs/world.md)."""
    from copskin.hardware.deploy import ObservationBuilder, load_sidecar
    from copskin.robot.pads import pad_normals
    from copskin.tactile.cop import CoPModel
    from copskin.tactile.xela import allegro_right

    side = load_sidecar(exported / "policy.onnx")
    tip = allegro_right()["index_tip"]
    p = np.array([0.0, 0.0357, 0.0])
    p[2] = 0.016  # on the tip's surface fit near its end (pad_normals defines the simulator's normal)
    n = pad_normals("tip", p)
    f_sim = 2.0 * n  # the simulator's normal-only force: 2 N along the surface normal
    taxels = CoPModel(tip).cop_to_taxels(torch.tensor(f_sim), torch.tensor(p)).detach().numpy()
    forces = {m: np.zeros((30, 3)) for m in side["observation"]["modules"]}
    forces["index_tip"] = taxels
    k = ObservationBuilder(side).layout.index("index_tip/fx")
    default = ObservationBuilder(side, contact_gate=False).contact(forces)
    paper = ObservationBuilder(side, contact_gate=False, cop_method="paper", cop_normal="estimate").contact(forces)
    k -= 32
    err = lambda o: (np.linalg.norm(o[k:k + 3] - f_sim), np.linalg.norm(o[k + 3:k + 6] - p))  # noqa: E731
    (fd, pd), (fp, pp) = err(default), err(paper)
    assert fd < 0.1 * 2.0 and pd < 0.5e-3, (fd, pd)  # within 10 % of the force, 0.5 mm
    assert fp > 0.3 * 2.0 and pp > 2e-3, (fp, pp)  # the paper's: far off at the edge


@pytest.mark.parametrize("fmt", ["onnx", "pt"])
def test_onnx_and_torchscript_agree(exported, fmt):
    from copskin.hardware.deploy import Policy

    a, b = Policy(exported / "policy.onnx"), Policy(exported / f"policy.{fmt}")
    rng = np.random.default_rng(0)
    for _ in range(5):
        obs = rng.standard_normal(56).astype(np.float32)
        np.testing.assert_allclose(a.act(obs), b.act(obs), atol=1e-5)


def test_deploy_loop_on_the_emulator(exported, tmp_path, quick_rate):
    from copskin.cli import main
    from copskin.hardware.recorder import read_recording

    rec = tmp_path / "deploy.h5"
    assert main(["deploy", "--policy", str(exported / "policy.onnx"), "--hand", "emulator",
                 "--steps", "30", "--record", str(rec)]) == 0
    r = read_recording(rec)
    assert r["q"].shape == (30, 16) and r["obs"].shape == (30, 56)
    assert np.all(np.isfinite(r["q_target"]))
    # the emulated probe presses index_tip: the policy saw the touch
    from copskin.hardware.deploy import ObservationBuilder, load_sidecar
    names = ObservationBuilder(load_sidecar(exported / "policy.onnx")).layout
    fx = names.index("index_tip/fx")
    assert np.abs(r["obs"][-5:, fx:fx + 3]).max() > 0.1
    # targets move by at most the safety layer's per-tick limit
    assert np.abs(np.diff(r["q_target"], axis=0)).max() <= 0.05 + 1e-9


def test_watchdog_holds_on_stale_tactile_data(exported):
    from copskin.hardware.deploy import Policy, run_loop, load_sidecar
    from copskin.hardware.hand import IdealHand, SafetyConfig, SafetyLayer

    class NoFrames:
        def latest(self):
            return None

    side = load_sidecar(exported / "policy.onnx")
    hand = IdealHand()
    safety = SafetyLayer(SafetyConfig(max_age=0.1))
    q0 = hand.read().q.copy()
    stats = run_loop(Policy(exported / "policy.onnx"), side, NoFrames(), hand, safety, steps=5)
    assert stats.holds == 5 and safety.counters["holds"] == 5
    np.testing.assert_allclose(hand.read().q, q0, atol=1e-6)


def test_deploy_estimator_follows_the_training_observation(exported):
    """A policy trained on the simulator's contact CoP deploys with refined + surface (its
    sidecar says no taxel path); one trained through the taxels (round trip or mask) with the
    estimator it trained on; explicit choices win."""
    from copskin.hardware.policy import ObservationBuilder, deploy_estimator, load_sidecar

    side = load_sidecar(exported / "policy.onnx")
    obs = side["observation"]
    assert obs["round_trip"] is False and obs["taxel_mask"] == 0.0 and obs["cop_method"] == "paper"
    assert deploy_estimator(side) == ("refined", "surface")
    assert ObservationBuilder(side).cop_method == "refined"
    rt = dict(side, observation=dict(obs, round_trip=True))
    assert deploy_estimator(rt) == ("paper", "estimate")
    masked = dict(side, observation=dict(obs, taxel_mask=0.4, cop_method="refined", cop_normal="surface"))
    assert deploy_estimator(masked) == ("refined", "surface")
    assert deploy_estimator(rt, "refined") == ("refined", "estimate")
    assert deploy_estimator(rt, None, "surface") == ("paper", "surface")
    old = dict(side, observation={k: v for k, v in obs.items() if k not in ("round_trip", "taxel_mask")})
    assert deploy_estimator(old) == ("refined", "surface")  # sidecars exported before these keys
