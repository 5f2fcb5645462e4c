"""The Task base class on a small real task (tests/tasks/conftest.py: a ball dropped on the
palm): VecEnv contract, observation layout, rewards, resets, seeds, delays, divergence."""

import pytest
import torch

from copskin.tactile.representations import REPRESENTATIONS
from copskin.tasks import make_config
from copskin.tasks.observations import ObsConfig

torch.set_num_threads(1)

CONTACT_DIM = {"base": 0, "bin": 3, "mag": 3, "vec": 9, "pos": 9, "cop": 18, "taxel": 3 * 3 * 24}


@pytest.mark.parametrize("rep", REPRESENTATIONS)
def test_observation_dims_and_groups(drop_task, rep):
    env = drop_task(obs=rep, num_envs=2)
    td = env.get_observations()
    assert set(td.keys()) == {"actor", "critic", "teacher"}
    d_actor = 32 + CONTACT_DIM[rep]
    # the teacher's: targets, previous action, then the (delayed) teacher state of the task
    assert td["teacher"].shape == (2, 32 + env.teacher_state().shape[-1])
    assert td["actor"].shape == (2, d_actor) and td["actor"].dtype == torch.float32
    assert td["critic"].shape == (2, d_actor + 6)
    assert torch.equal(td["critic"][:, :d_actor], td["actor"])
    # the actor layout names proprioception, previous action and contact only: no privileged term
    names = env.obs_pipe.actor_layout()
    assert len(names) == d_actor
    assert not any(n.startswith("ball/") or n.startswith("privileged") for n in names)
    assert torch.allclose(td["critic"][:, d_actor:].double(), env.privileged(), atol=1e-6)


def test_actor_does_not_change_with_privileged_state(drop_task):
    env = drop_task(num_envs=2, randomize=False)
    assert not env.cfg.observation.noise.enabled
    a0 = env.obs_pipe.actor(env.actions)
    # the ball's velocity is privileged: change it without stepping, the actor is unchanged
    env.backend.qvel[:, env.ball_v:env.ball_v + 3] = 0.7
    assert torch.equal(env.obs_pipe.actor(env.actions), a0)
    assert not torch.allclose(env.privileged()[:, 3:], torch.zeros(2, 3, dtype=torch.float64))


def test_step_contract_and_rewards_by_hand(drop_task):
    env = drop_task(num_envs=3)
    g = torch.Generator().manual_seed(1)
    for _ in range(3):
        act = torch.rand(3, 16, generator=g) * 2 - 1
        obs, rew, dones, extras = env.step(act)
    assert rew.shape == (3,) and rew.dtype == torch.float32
    assert dones.shape == (3,) and extras["time_outs"].shape == (3,)
    assert {"/reward/ball_height", "/reward/joint_speed", "/diverged"} <= set(extras["log"])
    height = env.ball_pos()[:, 2] - env.palm_z
    speed = env.joint_vel().norm(dim=-1)
    expect = height - 0.1 * speed
    assert torch.allclose(rew.double(), expect, atol=1e-6)
    assert abs(extras["log"]["/reward/joint_speed"] - float(-0.1 * speed.mean())) < 1e-9
    # the actor's previous-action block holds the clipped last action
    assert torch.allclose(obs["actor"][:, 16:32], act.clamp(-1, 1))


def test_time_outs_truncate_and_reset(drop_task):
    env = drop_task(num_envs=2, episode_s=0.15)  # 3 control steps at 20 Hz
    assert env.max_episode_length == 3
    for k in range(3):
        _, _, dones, extras = env.step(torch.zeros(2, 16))
    assert dones.tolist() == [1, 1] and extras["time_outs"].tolist() == [True, True]
    assert env.episode_length_buf.tolist() == [0, 0]
    assert "/episode/ball_height" in extras["log"] and abs(extras["log"]["/episode/length_s"] - 0.15) < 1e-9


def test_resets_touch_only_finished_envs(drop_task):
    a, b = drop_task(num_envs=4, seed=5), drop_task(num_envs=4, seed=5)
    for _ in range(2):
        a.step(torch.zeros(4, 16))
        b.step(torch.zeros(4, 16))
    assert torch.equal(a.backend.qpos, b.backend.qpos)
    b.backend.qpos[1, b.ball_q + 2] = b.palm_z - 0.2  # env 1 of b: the ball fell
    _, _, d_a, _ = a.step(torch.zeros(4, 16))
    _, _, d_b, ex = b.step(torch.zeros(4, 16))
    assert d_a.tolist() == [0, 0, 0, 0] and d_b.tolist() == [0, 1, 0, 0]
    assert ex["terminated"].tolist() == [False, True, False, False] and not ex["time_outs"].any()
    others = [0, 2, 3]
    assert torch.equal(a.backend.qpos[others], b.backend.qpos[others])
    assert torch.equal(a.targets[others], b.targets[others])
    assert b.episode_length_buf.tolist() == [3, 0, 3, 3]
    assert float(b.ball_pos()[1, 2]) > b.palm_z  # env 1 restarted above the palm


def test_seeds_reproduce_runs(drop_task):
    def run(seed):
        env = drop_task(num_envs=3, seed=seed, obs="taxel")
        g = torch.Generator().manual_seed(0)
        out = []
        for _ in range(4):
            obs, rew, _, _ = env.step(torch.rand(3, 16, generator=g) * 2 - 1)
            out.append((obs["critic"].clone(), rew.clone()))
        return out

    r1, r2, r3 = run(7), run(7), run(8)
    assert all(torch.equal(x[0], y[0]) and torch.equal(x[1], y[1]) for x, y in zip(r1, r2))
    assert not torch.equal(r1[-1][0], r3[-1][0])


def test_joint_observation_delay_impulse(drop_task):
    # joint delay 0.05 s = one control step: a kick of the targets shows in q one step later
    env = drop_task(num_envs=1, randomize=False)
    assert not env.cfg.observation.noise.enabled
    env.step(torch.zeros(1, 16))
    q_true_before = env.joint_pos().clone()
    act = torch.zeros(1, 16)
    act[0, 1] = 1.0  # index_1 flexes
    obs1, *_ = env.step(act)
    q_true_after = env.joint_pos().clone()
    assert float(q_true_after[0, 1] - q_true_before[0, 1]) > 5e-3
    assert torch.allclose(obs1["actor"][0, :16].double(), q_true_before[0], atol=1e-6)
    obs2, *_ = env.step(torch.zeros(1, 16))
    assert torch.allclose(obs2["actor"][0, :16].double(), q_true_after[0], atol=1e-6)


def test_contact_delay_is_per_environment(drop_task):
    env = drop_task(num_envs=64)
    d = env.obs_pipe.contact_delay_s
    assert float(d.min()) >= 0.05 and float(d.max()) <= 0.1 and float(d.std()) > 0.005
    steps = env.obs_pipe.f_buf.delays
    assert set(steps.tolist()) == {1, 2}


def test_divergence_resets_and_reports(drop_task):
    env = drop_task(num_envs=3)
    env.backend.qvel[2, env.ball_v] = 1e6
    obs, rew, dones, extras = env.step(torch.zeros(3, 16))
    assert extras["diverged"].tolist() == [False, False, True]
    assert dones[2] == 1 and rew[2] == 0 and extras["log"]["/diverged"] == 1.0
    assert torch.isfinite(obs["critic"]).all() and env.diverged_total == 1
    assert float(env.backend.qvel[2].abs().max()) < 1.0


def test_make_config_routes_overrides():
    with pytest.raises(ValueError, match="task name"):
        make_config("juggling")
    with pytest.raises(ValueError, match="representation"):
        ObsConfig(representation="bogus").validate()
    with pytest.raises(ValueError, match="ObsConfig round_trip: expected a bool"):
        ObsConfig(round_trip="yes").validate()


def test_config_yaml_round_trip(tmp_path):
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parent))
    from conftest import DropConfig

    cfg = DropConfig(num_envs=8, obs="vec", seed=3)
    cfg.randomization.kp_scale = (0.9, 1.1)
    cfg.validate()
    path = cfg.save(tmp_path / "cfg.yaml")
    back = DropConfig.load(path)
    assert back == cfg and back.observation.modules == cfg.observation.modules


def test_taxel_mask_drops_raw_taxels_for_every_representation():
    from copskin import tasks

    full = tasks.make("balance", num_envs=4, obs="taxel", seed=0, noise=False)
    masked = tasks.make("balance", num_envs=4, obs="taxel", seed=0, noise=False, taxel_mask=0.4)
    assert masked.cfg.observation.taxel_mask == 0.4 and not masked.cfg.observation.noise.enabled
    for env in (full, masked):
        for _ in range(3):  # past the contact delay
            env.step(torch.zeros(4, 16))
    t_full = full.obs_pipe.contact_encoding().reshape(4, 4, 30, 3)
    t_mask = masked.obs_pipe.contact_encoding().reshape(4, 4, 30, 3)
    act_f = full.obs_pipe.a_buf.get() > 0.5
    act_m = masked.obs_pipe.a_buf.get() > 0.5
    assert bool(act_f.any()) and bool(act_m.any())
    assert not bool((t_full.norm(dim=-1) == 0)[act_f].any())  # cop_to_taxels spreads over every taxel
    zero_mask = (t_mask.norm(dim=-1) == 0)[act_m]
    assert zero_mask.sum(-1).tolist() == [12] * int(act_m.sum())   # round(0.4 · 30) dropped per module
    # the cop encoding is recomputed from the masked taxels: it moves, and stays finite
    cop_m = tasks.make("balance", num_envs=4, obs="cop", seed=0, noise=False, taxel_mask=0.4)
    cop_f = tasks.make("balance", num_envs=4, obs="cop", seed=0, noise=False)
    for env in (cop_m, cop_f):
        for _ in range(3):
            env.step(torch.zeros(4, 16))
    a, b = cop_m.obs_pipe.contact_encoding(), cop_f.obs_pipe.contact_encoding()
    assert torch.isfinite(a).all() and not torch.allclose(a, b)
