import pytest

from copskin.rl.config import RunConfig, preset


def test_paper_setup_in_rsl_rl_format():
    cfg = preset("cpu", task="balance", obs="cop")
    d = cfg.rsl_rl_dict()
    assert d["num_steps_per_env"] == 16
    assert preset("gpu", task="insertion").rsl_rl_dict()["num_steps_per_env"] == 64
    assert preset("gpu", task="insertion").num_envs == 4096
    assert d["obs_groups"] == {"actor": ["actor"], "critic": ["critic"]}
    alg = d["algorithm"]
    assert alg["class_name"] == "PPO"
    assert (alg["num_learning_epochs"], alg["num_mini_batches"]) == (5, 4)
    assert (alg["gamma"], alg["lam"], alg["clip_param"], alg["entropy_coef"]) == (0.99, 0.95, 0.2, 0.005)
    assert (alg["learning_rate"], alg["schedule"], alg["desired_kl"]) == (5e-4, "adaptive", 0.016)
    for k in ("actor", "critic"):
        m = d[k]
        assert m["class_name"] == "RNNModel" and m["rnn_type"] == "gru"
        assert (m["rnn_hidden_dim"], m["rnn_num_layers"], m["hidden_dims"]) == (256, 1, [256, 128])
        assert m["activation"] == "elu" and m["obs_normalization"] is True
    assert "distribution_cfg" in d["actor"] and "distribution_cfg" not in d["critic"]
    mlp = preset("cpu", arch="mlp", history=10).rsl_rl_dict()
    assert mlp["actor"]["class_name"] == "MLPModel" and mlp["actor"]["hidden_dims"] == [512, 256, 128]
    assert "rnn_hidden_dim" not in mlp["critic"]


def test_rsl_rl_builds_the_models_from_the_dict():
    """rsl-rl's own resolver accepts the dict (names and arguments of its 5.x API)."""
    import torch
    from rsl_rl.utils import resolve_class
    from tensordict import TensorDict

    d = preset("cpu").rsl_rl_dict()
    obs = TensorDict({"actor": torch.zeros(3, 10), "critic": torch.zeros(3, 14)}, batch_size=[3])
    cls, kw = resolve_class(d["actor"])
    actor = cls(obs, d["obs_groups"], "actor", 16, **kw)
    assert actor.rnn.rnn.hidden_size == 256 and actor.is_recurrent
    assert actor(obs).shape == (3, 16)
    cls, kw = resolve_class(d["critic"])
    assert cls(obs, d["obs_groups"], "critic", 1, **kw)(obs).shape == (3, 1)


def test_yaml_round_trip(tmp_path):
    cfg = preset("cpu", task="insertion", obs="taxel", arch="mlp", history=20, seed=3,
                 task_overrides={"shape": "all", "episode_s": 5.0})
    cfg.ppo.entropy_coef = 0.01
    cfg.save(tmp_path / "run.yaml")
    back = RunConfig.load(tmp_path / "run.yaml")
    assert back == cfg
    assert isinstance(back.actor.hidden_dims, tuple)


@pytest.mark.parametrize("kw, word", [
    (dict(obs="force"), "obs"), (dict(arch="lstm"), "arch"), (dict(arch="gru", history=3), "history"),
    (dict(num_envs=0), "num_envs"), (dict(device="tpu"), "device"),
])
def test_bad_config_names_the_field(kw, word):
    with pytest.raises(ValueError, match=word):
        preset("cpu", **kw)


def test_dotted_run_overrides_from_the_command_line():
    import argparse

    from copskin.cli import train as train_cli

    p = argparse.ArgumentParser()
    train_cli.add_arguments(p)
    args = p.parse_args(["--obs", "vec", "--rl", "ppo.learning_rate=3e-4", "--rl", "actor.init_std=0.5",
                         "--rl", "critic.hidden_dims=[64, 32]", "--set", "reward_dt=true"])
    cfg = train_cli.config_from_args(args)
    assert cfg.ppo.learning_rate == 3e-4 and cfg.actor.init_std == 0.5 and cfg.critic.init_std == 1.0
    assert cfg.critic.hidden_dims == (64, 32) and cfg.task_overrides == {"reward_dt": True}
    # the command line's errors name the argument (copskin.cli prints them as one line, exit 2)
    from copskin.errors import UsageError

    with pytest.raises(UsageError, match="^--rl ppo.learning_rat: .*no field 'learning_rat'"):
        train_cli.config_from_args(p.parse_args(["--rl", "ppo.learning_rat=1"]))
    with pytest.raises(UsageError, match="^--rl ppo.schedule: .*expected a str"):
        train_cli.config_from_args(p.parse_args(["--rl", "ppo.schedule=3"]))
    with pytest.raises(UsageError, match="^--rl: RunConfig num_envs: expected >= 1"):
        train_cli.config_from_args(p.parse_args(["--rl", "num_envs=0"]))
    with pytest.raises(UsageError, match="^--set 'reward_dt': expected KEY=VALUE"):
        train_cli.config_from_args(p.parse_args(["--set", "reward_dt"]))


def test_task_table_overrides_from_the_command_line(tmp_path):
    """``--set`` reaches the task's reward and randomization tables by dotted key; the run's
    task config carries them, and a wrong term is named with the valid ones."""
    import argparse

    from copskin import tasks
    from copskin.errors import UsageError
    from copskin.cli import train as train_cli

    p = argparse.ArgumentParser()
    train_cli.add_arguments(p)
    args = p.parse_args(["--set", "rewards.goal_distance.weight=2", "--set", "randomization.ball_mass=[0.1, 0.2]",
                         "--set", "rewards.action_diff.scale=8"])
    cfg = train_cli.config_from_args(args)
    assert cfg.task_overrides == {"rewards.goal_distance.weight": 2, "randomization.ball_mass": [0.1, 0.2],
                                  "rewards.action_diff.scale": 8}
    back = RunConfig.load(cfg.save(tmp_path / "run.yaml"))
    tcfg = tasks.make_config(back.task, **back.task_overrides)
    assert tcfg.rewards.goal_distance.weight == 2.0 and tcfg.rewards.action_diff.scale == 8.0
    assert tcfg.randomization.ball_mass == (0.1, 0.2)
    with pytest.raises(UsageError, match=r"^--set: .*rewards has no field 'goal'; expected one of \['goal_distance'"):
        train_cli.config_from_args(p.parse_args(["--set", "rewards.goal.weight=2"]))


@pytest.mark.parametrize("arch", ["gru", "mlp"])
def test_scaled_output_layer_starts_near_the_zero_action(arch):
    import torch
    from rsl_rl.utils import resolve_class
    from tensordict import TensorDict

    torch.manual_seed(0)
    obs = TensorDict({"actor": torch.randn(64, 10), "critic": torch.randn(64, 14)}, batch_size=[64])
    mean_abs = {}
    for gain in (1.0, 0.01):
        cfg = preset("cpu", arch=arch)
        cfg.actor.output_gain = gain
        d = cfg.rsl_rl_dict()
        cls, kw = resolve_class(d["actor"])
        torch.manual_seed(1)
        actor = cls(obs, d["obs_groups"], "actor", 16, **kw)
        with torch.no_grad():
            mean_abs[gain] = float(actor(obs).abs().mean())  # the deterministic (mean) action
        assert float(actor.distribution.std_param.detach().mean()) == pytest.approx(cfg.actor.init_std)
    # same seed, same hidden layers: the mean action shrinks by the gain (bias zeroed)
    assert mean_abs[1.0] > 0.02 and mean_abs[0.01] / mean_abs[1.0] < 0.02
    c = preset("cpu")
    c.actor.output_gain = 0.0
    with pytest.raises(ValueError, match="output_gain"):
        c.validate()
