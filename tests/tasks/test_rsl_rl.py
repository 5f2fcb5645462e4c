"""The balance task trains under rsl-rl 5.x's OnPolicyRunner (one short iteration)."""

import pytest
import torch

torch.set_num_threads(1)
pytest.importorskip("rsl_rl")


def test_one_ppo_iteration_runs(tmp_path):
    from rsl_rl.runners import OnPolicyRunner

    from copskin import tasks

    env = tasks.make("balance", num_envs=4, obs="cop", seed=0)
    cfg = {
        "num_steps_per_env": 8, "save_interval": 1000, "seed": 0, "run_name": "smoke",
        "obs_groups": {"actor": ["actor"], "critic": ["critic"]},
        "algorithm": {"class_name": "PPO", "num_learning_epochs": 1, "num_mini_batches": 2,
                      "learning_rate": 5e-4, "schedule": "adaptive", "desired_kl": 0.016, "entropy_coef": 0.005},
        "actor": {"class_name": "MLPModel", "hidden_dims": [32], "activation": "elu", "obs_normalization": True,
                  "distribution_cfg": {"class_name": "GaussianDistribution", "init_std": 1.0}},
        "critic": {"class_name": "MLPModel", "hidden_dims": [32], "activation": "elu", "obs_normalization": True},
        "logger": "tensorboard",
    }
    runner = OnPolicyRunner(env, cfg, log_dir=None, device="cpu")
    before = [p.detach().clone() for p in runner.alg.actor.parameters()]
    runner.learn(num_learning_iterations=1)
    after = list(runner.alg.actor.parameters())
    assert any(not torch.equal(a, b) for a, b in zip(after, before))  # the policy was updated
    assert int(env.episode_length_buf.max()) <= env.max_episode_length
