import json
import math

import pytest
import torch

from copskin.rl.config import RunConfig
from copskin.rl.runner import RunExistsError, checkpoints, resolve_device, train


def _rows(run_dir):
    return [json.loads(x) for x in (run_dir / "metrics.jsonl").read_text().splitlines()]


def test_short_run_writes_checkpoints_logs_and_config(trained_run, small):
    rows = _rows(trained_run)
    assert [r["iteration"] for r in rows] == [0, 1, 2]
    # 8 envs x 8 steps per iteration
    assert [r["env_steps"] for r in rows] == [64, 128, 192]
    for r in rows:
        assert all(math.isfinite(v) for v in r["loss"].values())
        assert set(r["loss"]) >= {"value", "surrogate", "entropy"}
    assert [k for k, _ in checkpoints(trained_run)] == [0, 2]
    assert list(trained_run.glob("events.out.tfevents.*"))
    assert "Learning iteration 2/3" in (trained_run / "train.log").read_text()
    assert RunConfig.load(trained_run / "run.yaml") == small()
    assert (trained_run / "task.yaml").exists()
    ck = torch.load(checkpoints(trained_run)[-1][1], weights_only=False)
    assert ck["iter"] == 2 and ck["env_steps"] == 192
    assert not list(trained_run.glob("*.tmp"))


def test_resume_continues_iterations_and_learning_rate(tmp_path, small):
    first = train(small(iterations=2, save_interval=1), out=tmp_path, console=False)
    run_dir = first["run_dir"]
    saved = torch.load(run_dir / "model_1.pt", weights_only=False)
    lr_saved = saved["optimizer_state_dict"]["param_groups"][0]["lr"]
    with pytest.raises(RunExistsError, match="--resume"):
        train(small(), out=tmp_path, console=False)

    # the runner restores the saved learning rate (adaptive schedule state) before learning
    from copskin.rl.runner import build_runner, make_env

    cfg = RunConfig.load(run_dir / "run.yaml")
    runner = build_runner(cfg, make_env(cfg), None, "cpu")
    runner.load(str(run_dir / "model_1.pt"))
    assert runner.alg.learning_rate == pytest.approx(lr_saved)
    assert runner.alg.optimizer.param_groups[0]["lr"] == pytest.approx(lr_saved)

    # a run that died after its last checkpoint logged an iteration that resume discards
    with open(run_dir / "metrics.jsonl", "a") as fh:
        fh.write(json.dumps({"iteration": 2, "env_steps": 192, "mean_reward": 0.0}) + "\n")
    res = train(cfg, resume=run_dir, iterations=2, console=False)
    assert '"iteration": 2' in (run_dir / "metrics.discarded.jsonl").read_text()
    assert res["iteration"] == 3
    rows = _rows(run_dir)
    assert [r["iteration"] for r in rows] == [0, 1, 2, 3]
    assert [r["env_steps"] for r in rows] == [64, 128, 192, 256]
    assert [k for k, _ in checkpoints(run_dir)] == [0, 1, 2, 3]


def test_mlp_history_run(tmp_path, small):
    res = train(small(arch="mlp", history=3, iterations=1), out=tmp_path, console=False)
    assert res["run_dir"].name == "cop-mlp3-s0"
    ck = torch.load(checkpoints(res["run_dir"])[-1][1], weights_only=False)
    # the actor's first layer sees 3 stacked actor observations (drop task, cop on 3 palm modules: 32 + 18)
    w = [v for k, v in ck["actor_state_dict"].items() if k.endswith("weight")][0]
    assert w.shape[1] == 3 * 50


def test_multi_gpu_device_path():
    assert resolve_device("cpu", {}) == "cpu"
    assert resolve_device("cuda", {"WORLD_SIZE": "1"}) == "cuda"
    assert resolve_device("cuda", {"WORLD_SIZE": "4", "LOCAL_RANK": "2"}) == "cuda:2"
    assert resolve_device("cpu", {"WORLD_SIZE": "2", "LOCAL_RANK": "1"}) == "cpu"  # gloo ranks
    with pytest.raises(ValueError, match="WORLD_SIZE=2"):
        resolve_device("mps", {"WORLD_SIZE": "2", "LOCAL_RANK": "0"})


def test_cli_parses_the_issue_arguments():
    from copskin.cli import build_parser
    from copskin.cli.train import config_from_args

    args = build_parser("train").parse_args(
        ["train", "--task", "insertion", "--obs", "taxel", "--arch", "mlp", "--history", "10", "--seed", "4",
         "--num-envs", "32", "--iterations", "7", "--device", "cuda", "--preset", "gpu", "--set", "shape=all"])
    cfg = config_from_args(args)
    assert (cfg.task, cfg.obs, cfg.arch, cfg.history, cfg.seed) == ("insertion", "taxel", "mlp", 10, 4)
    assert (cfg.num_envs, cfg.iterations, cfg.device, cfg.preset) == (32, 7, "cuda", "gpu")
    assert cfg.num_steps_per_env == 64 and cfg.task_overrides == {"shape": "all"}


@pytest.mark.parametrize("obs", ["base", "bin", "mag", "vec", "pos", "taxel", "cop"])
def test_every_representation_builds_and_acts(obs, small):
    from copskin.rl.runner import build_runner, make_env
    from copskin.tactile.representations import obs_dim

    cfg = small(obs=obs, num_envs=2)
    env = make_env(cfg)
    runner = build_runner(cfg, env, None, "cpu")
    counts = env.obs_pipe.taxel_counts
    assert runner.alg.actor.obs_dim == 32 + obs_dim(obs, counts)
    assert runner.alg.critic.obs_dim == env.obs_dims["critic"] > runner.alg.actor.obs_dim
    a = runner.alg.act(env.get_observations())
    assert a.shape == (2, 16) and bool(torch.isfinite(a).all())


def test_torchrun_environment_reaches_the_runner(tmp_path, small, monkeypatch):
    """Under torchrun (WORLD_SIZE > 1) train() hands the runner cuda:LOCAL_RANK (NCCL), or cpu
    (gloo ranks); rank 1 writes nothing."""
    import copskin.rl.runner as runner_mod

    seen = []

    def fake_build(cfg, env, log_dir, device):
        seen.append(device)
        raise RuntimeError("stop before rsl-rl")

    monkeypatch.setattr(runner_mod, "build_runner", fake_build)
    monkeypatch.setenv("WORLD_SIZE", "2")
    monkeypatch.setenv("LOCAL_RANK", "1")
    monkeypatch.setenv("RANK", "1")
    for device in ("cuda", "cpu"):
        with pytest.raises(RuntimeError, match="stop before rsl-rl"):
            train(small(device=device), out=tmp_path, console=False)
    assert seen == ["cuda:1", "cpu"]
    assert not list(tmp_path.rglob("run.yaml"))
