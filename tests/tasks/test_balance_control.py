"""The privileged scripted controller: the balance task is solvable with the hand's servos."""

import torch

from copskin import tasks
from copskin.rl.checks import ZeroPolicy
from copskin.rl.protocol import rollout
from copskin.tasks.balance_control import BallController


def _ttf(policy_factory, **kw):
    env = tasks.make("balance", num_envs=6, obs="cop", seed=3, **kw)
    r = rollout(policy_factory(env), env)
    return r["time_s"], r["terminated"]


def test_privileged_controller_keeps_the_ball_where_zero_action_drops_it():
    torch.set_num_threads(1)
    kw = dict(randomize=False, episode_s=4.0)
    t_zero, fell_zero = _ttf(lambda env: ZeroPolicy(env.num_actions), **kw)
    t_ctrl, fell_ctrl = _ttf(lambda env: BallController(env, kp=3.0, kd=0.8), **kw)
    # zero action: the fingers sag under the ball, the plate tilts, the ball slides off (~1 s)
    assert bool(fell_zero.all()) and float(t_zero.max()) < 1.5
    # the controller holds every ball for the whole episode
    assert not bool(fell_ctrl.any()) and float(t_ctrl.min()) == 4.0
    # no gains: the controller's actions are exactly the zero action's
    env = tasks.make("balance", num_envs=2, obs="cop", seed=3, **kw)
    env.reset()
    assert float(BallController(env, kp=0.0, kd=0.0)().abs().max()) < 1e-6


def test_exploration_noise_of_std_one_drops_even_the_controllers_ball():
    """Why balance's actor starts at std 0.3 (copskin.rl.config.INIT_STD), not rsl-rl's 1.0."""
    torch.set_num_threads(1)
    kw = dict(episode_s=4.0)
    t = {s: _ttf(lambda env: BallController(env, noise=s, seed=0), **kw)[0].mean().item() for s in (0.2, 1.0)}
    assert t[0.2] > t[1.0] + 1.0, t
    from copskin.rl.config import INIT_STD, preset
    assert preset("cpu", task="balance").actor.init_std == INIT_STD["balance"] == 0.3


def test_hand_tilt_bias_tilts_the_hand_consistently():
    torch.set_num_threads(1)
    kw = dict(randomize=False, episode_s=4.0)
    env = tasks.make("balance", num_envs=2, obs="cop", seed=3, hand_tilt_bias=(0.02, 0.0), **kw)
    level = tasks.make("balance", num_envs=2, obs="cop", seed=3, **kw)
    t_tilt = rollout(ZeroPolicy(16), env)["time_s"]
    t_level = rollout(ZeroPolicy(16), level)["time_s"]
    # held still, the tilted plate sheds the ball sooner (measured 0.80 s against 1.05 s)
    assert float(t_tilt.max()) < float(t_level.min()) - 0.15
