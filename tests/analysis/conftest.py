"""Short-trained ball-balancing runs (a GRU and an MLP-with-history one) for the analysis tests."""

import pytest
import torch

torch.set_num_threads(1)


def tiny_cfg(arch="gru", history=None):
    """The paper's structure at toy sizes: 8 environments, 2 iterations of 16 steps."""
    from copskin.rl.config import preset

    cfg = preset("cpu", task="balance", obs="cop", arch=arch, history=history, num_envs=8, iterations=2,
                 save_interval=2, num_steps_per_env=16)
    if arch == "gru":
        cfg.actor.rnn_hidden_dim = cfg.critic.rnn_hidden_dim = 32
        cfg.actor.hidden_dims = cfg.critic.hidden_dims = (32, 32)
    else:
        cfg.actor.hidden_dims = cfg.critic.hidden_dims = (64, 24)
    return cfg


@pytest.fixture(scope="session")
def balance_run(tmp_path_factory):
    from copskin.rl.runner import train

    return train(tiny_cfg(), out=tmp_path_factory.mktemp("runs"), console=False)["run_dir"]


@pytest.fixture(scope="session")
def balance_mlp_run(tmp_path_factory):
    from copskin.rl.runner import train

    return train(tiny_cfg("mlp", 3), out=tmp_path_factory.mktemp("runs_mlp"), console=False)["run_dir"]
