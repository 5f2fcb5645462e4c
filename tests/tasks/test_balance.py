"""Ball balancing: observation layout, reward terms by hand, randomization ranges, seeds,
physics sanity (hold-still, tilted plate), divergence, evaluation balls."""

import math

import numpy as np
import pytest
import torch

from copskin import tasks
from copskin.tactile.representations import REPRESENTATIONS
from copskin.tasks.quat import quat_mul_t as _quat_mul
from copskin.tasks.balance_scene import BALLS, SUPPORT_PITCH, SUPPORT_Q, support_check

torch.set_num_threads(1)

CONTACT_DIM = {"base": 0, "bin": 4, "mag": 4, "vec": 12, "pos": 12, "cop": 24, "taxel": 360}


@pytest.fixture(scope="module")
def env16():
    return tasks.make("balance", num_envs=16, obs="cop", seed=0)


def test_support_pose_is_level_and_uses_the_pads():
    geo = support_check(SUPPORT_Q, SUPPORT_PITCH)
    assert geo["height_spread"] < 2e-4          # the four tips within 0.2 mm of one height
    assert geo["pad_margin"] >= 1.9e-3          # index/middle/ring touch with their taxel pads
    assert geo["finger_span"] >= 0.07 - 1e-4 and geo["thumb_span"] >= 0.065 - 1e-4
    assert geo["inside"] <= -0.005              # every tip >= 5 mm inside the 12 cm plate
    assert geo["inradius"] > 0.022              # the ball's start region (±1.5 cm) fits in the support


@pytest.mark.parametrize("rep", REPRESENTATIONS)
def test_observation_dims(rep):
    env = tasks.make("balance", num_envs=2, obs=rep, seed=0)
    td = env.get_observations()
    d = 32 + CONTACT_DIM[rep]
    assert td["actor"].shape == (2, d) and td["critic"].shape == (2, d + 22)
    assert torch.equal(td["critic"][:, :d], td["actor"])
    names = env.obs_pipe.actor_layout()
    assert len(names) == d and len(env.privileged_layout()) == 22
    priv = ("plate", "ball", "goal")
    assert not any(n.startswith(priv) for n in names)


def test_reward_terms_by_hand_for_a_crafted_state():
    env = tasks.make("balance", num_envs=2, obs="cop", seed=0, randomize=False)
    b = env.backend
    yaw = 0.2
    pq = torch.tensor([math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)], dtype=torch.float64)
    plate = env.plate_default + torch.tensor([0.03, -0.01, 0.02], dtype=torch.float64)  # lifted off the tips
    # ball 1 cm, 2 cm off the plate centre along the plate's own axes, resting on it
    local = torch.tensor([0.01, 0.02, env.cfg.plate_half_thickness + env.ball_spec.radius], dtype=torch.float64)
    R = torch.tensor([[math.cos(yaw), -math.sin(yaw), 0], [math.sin(yaw), math.cos(yaw), 0], [0, 0, 1]],
                     dtype=torch.float64)
    b.qpos[:, env.plate_q:env.plate_q + 3] = plate
    b.qpos[:, env.plate_q + 3:env.plate_q + 7] = pq
    b.qpos[:, env.ball_q:env.ball_q + 3] = plate + R @ local
    b.qpos[1, env.ball_q + 2] = env.plate_top0 - env.ball_spec.radius - 0.01   # env 1: the ball has fallen
    b.qvel[:] = 0
    b.qvel[:, env.ball_v:env.ball_v + 3] = torch.tensor([0.3, 0.0, 0.0], dtype=torch.float64)
    b.qvel[:, env.plate_v:env.plate_v + 3] = torch.tensor([0.0, 0.1, 0.0], dtype=torch.float64)
    b.forward()
    env._refresh_contact()
    env.actions = torch.full((2, 16), 0.5, dtype=torch.float64)
    env.prev_actions = torch.zeros(2, 16, dtype=torch.float64)
    terms = {t.name: (t.weight, t.value) for t in env.reward_terms()}
    # Table 6 weights (penalties signed)
    assert {k: w for k, (w, _) in terms.items()} == {"goal_distance": 1.0, "plate_contact": 0.2,
                                                      "ball_plate_velocity": -1.0, "plate_position": -1.0,
                                                      "plate_yaw": -1.0, "ball_fallen": -200.0, "action_diff": -1.0}
    v = {k: val for k, (_, val) in terms.items()}
    assert torch.allclose(v["goal_distance"][0], torch.tensor(math.exp(-math.hypot(0.01, 0.02) / 0.05),
                                                              dtype=torch.float64), atol=1e-9)
    assert v["plate_contact"].tolist() == [0.0, 0.0]  # lifted 2 cm: no fingertip touches it
    assert abs(float(v["ball_plate_velocity"][0]) - math.tanh(math.hypot(0.3, 0.1) / 0.3)) < 1e-12
    assert abs(float(v["plate_position"][0]) - math.tanh(math.sqrt(0.03**2 + 0.01**2 + 0.02**2) / 0.15)) < 1e-12
    assert abs(float(v["plate_yaw"][0]) - math.tanh(0.2 / 0.5)) < 1e-12
    assert v["ball_fallen"].tolist() == [0.0, 1.0]
    assert abs(float(v["action_diff"][0]) - math.tanh(16 * 0.25 / 16.0)) < 1e-12
    # and with the plate on the tips (one step after a reset) the contact term counts the touching pads
    env.reset()
    env.step(torch.zeros(2, 16))
    n_active = env.contact.active.sum(-1).double()
    v2 = {t.name: t.value for t in env.reward_terms()}
    assert torch.equal(v2["plate_contact"], n_active) and bool((n_active >= 2).all())


def test_randomization_samples_lie_in_the_table_ranges():
    env = tasks.make("balance", num_envs=128, obs="base", seed=1)
    c, bt = env.cfg, env.backend.batch
    mb = bt.expanded("body_mass")[:, env.ball_id]
    mp = bt.expanded("body_mass")[:, env.plate_id]
    fr = bt.expanded("geom_friction")
    for x, (lo, hi) in ((mb, (0.05, 0.25)), (mp, (0.035, 0.055)), (fr[:, env.ball_geom, 0], (0.0, 0.01)),
                        (fr[:, env.plate_geom, 0], (0.0, 0.01)), (fr[:, env.hand_geoms.numpy(), 0], (1.8, 1.9))):
        assert x.min() >= lo and x.max() <= hi and x.max() - x.min() > 0.7 * (hi - lo)
    kp = bt.expanded("actuator_gainprm")[:, env.act_ids.numpy(), 0]
    kv = -bt.expanded("actuator_biasprm")[:, env.act_ids.numpy(), 2]
    assert kp.min() >= 0.8 * 6.0 - 1e-12 and kp.max() <= 1.2 * 6.0 + 1e-12 and kp.std() > 0.5
    assert kv.min() >= 0.7 * 0.15 - 1e-12 and kv.max() <= 1.3 * 0.15 + 1e-12
    # hand roll/pitch: the palm's rotation relative to the nominal within 0.02 rad per axis
    q = torch.from_numpy(bt.expanded("body_quat")[:, env.palm_id].copy())
    q0inv = env.palm_quat0 * torch.tensor([1.0, -1, -1, -1], dtype=torch.float64)
    rel = _quat_mul(q, q0inv.expand(len(q), 4))
    ang = 2 * torch.atan2(rel[:, 1:].norm(dim=-1), rel[:, 0].abs())
    assert float(ang.max()) <= math.sqrt(2) * 0.02 + 1e-9 and float(rel[:, 3].abs().max()) < 1e-3
    # ball offsets scaled to the support triangle: ±5 cm × 0.3
    off = env._ball_offset
    assert float(off.abs().max()) <= 0.015 and float(off.abs().max()) > 0.0125
    assert float(env.obs_pipe.contact_delay_s.min()) >= 0.05 and float(env.obs_pipe.contact_delay_s.max()) <= 0.1


def test_seeds_reproduce(env16):
    def run(seed):
        env = tasks.make("balance", num_envs=4, obs="cop", seed=seed)
        g = torch.Generator().manual_seed(0)
        for _ in range(3):
            obs, rew, *_ = env.step(torch.rand(4, 16, generator=g) * 2 - 1)
        return obs["critic"], rew

    (o1, r1), (o2, r2), (o3, _) = run(3), run(3), run(4)
    assert torch.equal(o1, o2) and torch.equal(r1, r2) and not torch.equal(o1, o3)


def test_hold_still_keeps_the_plate_on_the_fingertips():
    env = tasks.make("balance", num_envs=16, obs="cop", seed=2)
    worst_dz, worst_dz_supported, worst_dxy, n_touch, n_supported = 0.0, 0.0, 0.0, 0, 0
    for _ in range(40):  # 2 s of zero action (balls roll off and those episodes restart)
        env.step(torch.zeros(16, 16))
        dp = env.plate_pos() - env.plate_default
        worst_dz = max(worst_dz, float(dp[:, 2].abs().max()))
        worst_dxy = max(worst_dxy, float(dp[:, :2].norm(dim=-1).max()))
        # while the ball is over the support triangle the plate rests on the pads (from the
        # first step on: a reset places the plate 0.2 mm above the highest tip)
        inside = (env.goal_offset()[:, :2].norm(dim=-1) < 0.018) & (env.episode_length_buf > 0)
        n_supported += int(inside.sum())
        if inside.any():
            worst_dz_supported = max(worst_dz_supported, float(dp[inside, 2].abs().max()))
            n_touch += int((env.contact.active[inside, :3].sum(-1) >= 1).sum())
    assert n_supported > 100
    # (the ±0.05 rad joint offsets alone move the tips by up to ~8 mm)
    assert worst_dz_supported < 0.01
    assert n_touch >= 0.97 * n_supported  # a finger pad feels the plate (a bounce may lift it briefly)
    # a ball rolling past the support tips the plate, but it never leaves the hand
    assert worst_dz < 0.025 and worst_dxy < 0.02
    assert env.diverged_total == 0


def test_ball_rolls_off_a_tilted_plate():
    theta = 0.15
    env = tasks.make("balance", num_envs=2, obs="cop", seed=0, randomize=False)
    tilt = torch.tensor([math.cos(theta / 2), 0.0, math.sin(theta / 2), 0.0], dtype=torch.float64)
    env.palm_quat0 = _quat_mul(tilt, env.palm_quat0)
    env.reset()
    start = env.ball_pos().clone()
    fell_at = None
    for k in range(40):
        _, _, dones, extras = env.step(torch.zeros(2, 16))
        if fell_at is None and bool(extras["terminated"][0]):
            fell_at = (k + 1) * env.control_dt
            break
        last = env.ball_pos().clone()
    assert fell_at is not None
    # a positive tilt about y lowers world +x: the ball goes downhill along +x
    assert float(last[0, 0] - start[0, 0]) > 0.02
    # it cannot fall before a frictionless slide from the centre to the thumb's support line
    # (4.8 cm: beyond it the plate tips) and falls before rolling (×√(7/5)) to the plate edge
    g_s = 9.81 * math.sin(theta)
    t_lo = math.sqrt(2 * 0.048 / g_s)
    t_hi = math.sqrt(2 * env.cfg.plate_half / g_s) * math.sqrt(7 / 5) + 0.3
    assert t_lo * 0.9 < fell_at < t_hi, (t_lo, fell_at, t_hi)
    # level hand: the same ball at the centre stays on for 1 s
    flat = tasks.make("balance", num_envs=2, obs="cop", seed=0, randomize=False)
    for _ in range(20):
        _, _, dones, extras = flat.step(torch.zeros(2, 16))
        assert not extras["terminated"].any()


def test_random_actions_do_not_diverge_short():
    env = tasks.make("balance", num_envs=16, obs="cop", seed=3, nthread=1)
    g = torch.Generator().manual_seed(0)
    for _ in range(60):
        obs, rew, _, _ = env.step(torch.rand(16, 16, generator=g) * 2 - 1)
        assert torch.isfinite(obs["critic"]).all() and torch.isfinite(rew).all()
    assert env.diverged_total == 0


@pytest.mark.slow
def test_random_actions_do_not_diverge_1000_steps_64_envs():
    env = tasks.make("balance", num_envs=64, obs="cop", seed=4, nthread=2)
    g = torch.Generator().manual_seed(0)
    for _ in range(1000):
        obs, rew, _, _ = env.step(torch.rand(64, 16, generator=g) * 2 - 1)
        assert torch.isfinite(obs["critic"]).all() and torch.isfinite(rew).all()
    assert env.diverged_total == 0


@pytest.mark.parametrize("name", ["tennis", "baseball", "moon", "field_hockey"])
def test_evaluation_balls(name):
    env = tasks.make("balance", num_envs=2, obs="cop", seed=0, ball=name)
    ball = BALLS[name]
    m = env.model
    assert abs(m.geom_size[env.ball_geom, 0] - ball.radius) < 1e-12
    np.testing.assert_allclose(env.backend.batch.expanded("body_mass")[:, env.ball_id], ball.mass) \
        if env.backend.batch.expanded("body_mass") is not None else None
    assert abs(m.body_mass[env.ball_id] - ball.mass) < 1e-12 and m.geom_condim[env.ball_geom] == 6
    assert env.max_episode_length == round(env.cfg.eval_cap_s / env.control_dt)
    assert 0.0325 <= ball.radius <= 0.0375 and 0.04 <= ball.mass <= 0.165


def test_bad_options():
    with pytest.raises(ValueError, match="ball"):
        tasks.make("balance", num_envs=1, ball="bowling")
    with pytest.raises(ValueError, match="unknown option"):
        tasks.make("balance", num_envs=1, shape="hexagon")
    with pytest.raises(ValueError, match="representation"):
        tasks.make("balance", num_envs=1, obs="depth")


def test_goal_velocity_is_the_derivative_of_the_plate_frame_offset():
    """The latent analysis's ball velocity: d/dt of the plate-frame offset, checked against a
    finite difference over one physics step (positions advance by h · v_{t+1} in MuJoCo), on a
    tilted hand so that the ball rolls and the plate rotates."""
    env = tasks.make("balance", num_envs=8, obs="cop", seed=0, hand_tilt=0.2, ball_offset_scale=0.9)
    for _ in range(4):
        env.step(torch.zeros(8, 16))
    h = env.cfg.timestep
    p0 = env.goal_offset().clone()
    env.backend.step(1)
    fd = (env.goal_offset() - p0) / h
    v = env.goal_velocity()
    scale = float(v.abs().max())
    assert scale > 0.1                                   # the ball does move
    assert float((fd - v).abs().max()) < 0.03 * scale
    # the plate's rotation matters: its relative velocity alone is far off
    qc = env.plate_quat() * torch.tensor([1.0, -1, -1, -1], dtype=torch.float64)
    from copskin.tasks.quat import quat_rotate_t as _quat_rotate

    naive = _quat_rotate(qc, env.ball_linvel() - env.plate_linvel())
    assert float((fd - naive).abs().max()) > 0.2 * scale
    st = env.probe_state()
    assert list(st) == ["ball_x", "ball_y", "ball_vx", "ball_vy"]
    torch.testing.assert_close(st["ball_vy"], v[:, 1])


def test_task_variables_read_the_simulated_draws():
    env = tasks.make("balance", num_envs=6, obs="cop", seed=3, ball_mass=(0.12, 0.12))
    var = env.task_variables()
    assert all(v.shape == (6,) for v in var.values())
    torch.testing.assert_close(var["ball_mass"], torch.full((6,), 0.12, dtype=torch.float64))
    assert torch.all((var["plate_mass"] >= 0.035) & (var["plate_mass"] <= 0.055))
    assert torch.all((var["hand_friction"] >= 1.8) & (var["hand_friction"] <= 1.9))
    assert len(torch.unique(var["plate_mass"])) == 6
    # the drawn offset is where the ball starts, in the plate frame
    torch.testing.assert_close(env.goal_offset()[:, :2], torch.stack([var["ball_x0"], var["ball_y0"]], -1))


def test_taxel_path_with_the_deploy_estimator_reproduces_the_plate_contact():
    """At the balance plate's contacts (the fingertips' ends, beyond the last taxel row), the
    observation's taxel round trip through the paper's estimator loses ~40 % of the force and
    moves the point ~3 mm; with ``cop_method="refined"``, ``cop_normal="surface"`` (the deploy
    defaults) it reproduces the simulator's contact (noise off, no delays)."""
    import dataclasses

    from copskin.tasks.observations import ObservationPipeline

    env = tasks.make("balance", 4, "cop", 0, noise=False, randomize=False)
    env.reset()
    zero = torch.zeros(4, 16)
    for _ in range(8):
        env.step(zero)
    c = env.contact
    assert int(c.active.sum()) >= 8  # three sensed fingertips per environment under the plate
    ids = torch.arange(4)
    out = {}
    for name, extra in (("paper", {}), ("deploy", {"cop_method": "refined", "cop_normal": "surface"})):
        ocfg = dataclasses.replace(env.cfg.observation, contact_delay=(0.0, 0.0), joint_delay=0.0, round_trip=True,
                                   **extra)
        pipe = ObservationPipeline(ocfg, 4, env.control_dt, torch.Generator().manual_seed(0))
        pipe.reset(ids, env.joint_pos(), c.force, c.point, c.active)
        out[name] = pipe.contact_encoding().reshape(4, -1, 6)
    a = c.active
    for name, tol_f, tol_p in (("deploy", 0.15, 0.5e-3),):
        f, p = out[name][..., :3][a], out[name][..., 3:][a]
        ratio = f.norm(dim=-1) / c.force[a].norm(dim=-1)
        assert float((ratio - 1).abs().max()) < tol_f, ratio
        assert float((p - c.point[a]).norm(dim=-1).max()) < tol_p
        cos = (f * c.force[a]).sum(-1) / (f.norm(dim=-1) * c.force[a].norm(dim=-1))
        assert float(cos.min()) > 0.999  # along the simulator's normal
    f, p = out["paper"][..., :3][a], out["paper"][..., 3:][a]
    assert float((f.norm(dim=-1) / c.force[a].norm(dim=-1)).median()) < 0.8
    assert float((p - c.point[a]).norm(dim=-1).median()) > 2e-3
    with pytest.raises(ValueError, match="cop_method"):
        tasks.make_config("balance", 2, cop_method="fast")
    with pytest.raises(ValueError, match="cop_normal"):
        tasks.make_config("balance", 2, cop_normal="sim")
