"""Curriculum difficulty, the teacher observation and the faster balance physics."""

import pytest
import torch

from copskin import tasks
from copskin.tasks.noise import NoiseConfig, scaled_noise


def test_scaled_noise_scales_magnitudes_and_keeps_probabilities():
    cfg = NoiseConfig()
    half = scaled_noise(cfg, 0.5)
    assert half.joint == pytest.approx(0.05) and half.point == pytest.approx(0.0005)
    assert half.force_rotation == pytest.approx(0.05)
    assert half.force_scale == pytest.approx((0.95, 1.05))
    assert half.force_prob == cfg.force_prob and half.point_prob == cfg.point_prob
    assert scaled_noise(cfg, 1.0) is cfg
    with pytest.raises(ValueError, match="level"):
        scaled_noise(cfg, 1.5)


def test_difficulty_zero_removes_delay_noise_and_randomization():
    env = tasks.make("balance", num_envs=6, obs="cop", seed=3)
    env.set_difficulty(0.0)
    env.reset()
    # randomization at the midpoints: P x 1.0, D x 1.0, ball mass 0.15 kg, no contact delay
    assert torch.allclose(env.kp, env.kp_nominal.expand_as(env.kp))
    assert torch.allclose(env.kv, env.kv_nominal.expand_as(env.kv))
    mb = torch.as_tensor(env.backend.field("body_mass")[:, env.ball_id].copy())
    assert torch.allclose(mb, torch.full_like(mb, 0.15))
    assert torch.all(env.obs_pipe.contact_delay_s == 0)
    for _ in range(3):
        obs, *_ = env.step(torch.zeros(6, 16))
    # no joint delay, no joint noise: the actor's q is the simulator's, exactly (float32)
    assert torch.allclose(obs["actor"][:, :16], env.joint_pos().float(), atol=1e-6)
    with pytest.raises(ValueError, match="set_difficulty"):
        env.set_difficulty(-0.1)


def test_full_difficulty_is_the_task_as_before():
    env = tasks.make("balance", num_envs=64, obs="cop", seed=3)
    assert env.difficulty == 1.0
    spread = env.kp / env.kp_nominal
    assert float(spread.min()) < 0.85 and float(spread.max()) > 1.15  # U(0.8, 1.2) per joint
    d = env.obs_pipe.contact_delay_s
    assert float(d.min()) >= 0.05 - 1e-12 and float(d.max()) <= 0.1 + 1e-12 and float(d.std()) > 0.005


def test_teacher_observation_is_targets_action_and_delayed_state():
    env = tasks.make("balance", num_envs=4, obs="vec", seed=1, contact_delay=(0.1, 0.1))
    gen = torch.Generator().manual_seed(0)
    states = []
    for _ in range(5):
        states.append(env.teacher_state().float().clone())
        a = 0.3 * torch.randn(4, 16, generator=gen)
        obs, _, dones, _ = env.step(a)
        assert not bool(dones.any())
    states.append(env.teacher_state().float().clone())
    t = obs["teacher"]
    assert t.shape == (4, 32 + env.teacher_state().shape[-1])
    assert torch.allclose(t[:, :16], env.targets.float())
    assert torch.allclose(t[:, 16:32], a.clamp(-1, 1))
    # contact delay 0.1 s = 2 control steps: the state two steps ago, exactly
    assert torch.allclose(t[:, 32:], states[-3], atol=1e-6)
    assert not torch.allclose(t[:, 32:], states[-1], atol=1e-6)


def test_tip_collisions_change_nothing_while_only_the_tips_touch():
    """Switching off every hand geom but the fingertips' leaves the physics identical while the
    plate rests on the tips (the other geoms never touch anything)."""
    from copskin.tasks.balance_scene import TIP_FINGERS

    kw = dict(num_envs=3, obs="cop", seed=2, randomize=False)
    a, b = tasks.make("balance", collide="all", **kw), tasks.make("balance", collide="tips", **kw)
    from copskin.robot.dynamics import hand_geom_ids

    names = [b.model.geom(int(g)).name for g in hand_geom_ids(b.model)]
    assert len(names) == 4 * 4 and all(any(f in n for f in TIP_FINGERS) and ("tip" in n or "link_3" in n)
                                       for n in names)
    assert len(hand_geom_ids(a.model)) > 40
    gen = torch.Generator().manual_seed(0)
    steps = 0
    for _ in range(40):
        act = 0.5 * torch.randn(3, 16, generator=gen)
        _, _, da, _ = a.step(act)
        _, _, db, _ = b.step(act)
        if bool(da.any()) or bool(db.any()):  # a falling ball may hit the thumb's links: episode over
            break
        steps += 1
        assert torch.allclose(a.backend.qpos, b.backend.qpos, atol=1e-9)
    assert steps >= 8


def test_balance_defaults_are_the_fast_physics():
    cfg = tasks.make_config("balance", num_envs=1)
    assert (cfg.timestep, cfg.substeps, cfg.taxel_sites, cfg.collide) == (0.01, 5, False, "tips")
    assert cfg.control_dt == pytest.approx(0.05)
    with pytest.raises(ValueError, match="collide"):
        tasks.make_config("balance", num_envs=1, collide="none")
