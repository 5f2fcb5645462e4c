import json

import numpy as np
import pytest

from copskin.rl.config import RunConfig


def _fake_run(root, obs, seed, values, steps_per_it=100):
    """A run directory as training writes it (run.yaml + metrics.jsonl), with chosen values."""
    cfg = RunConfig(task="drop", obs=obs, seed=seed)
    d = root / cfg.name
    cfg.save(d / "run.yaml")
    with open(d / "metrics.jsonl", "w") as fh:
        fh.write(json.dumps({"iteration": 0, "env_steps": steps_per_it, "mean_reward": None}) + "\n")
        for i, v in enumerate(values, start=1):
            fh.write(json.dumps({"iteration": i, "env_steps": (i + 1) * steps_per_it, "mean_reward": v}) + "\n")
        fh.write('{"iteration": 99, "env_st')  # a line cut by a crash is skipped
    return d


def test_curves_mean_std_over_seeds(tmp_path):
    from copskin.rl.plot import group_curves, plot_runs

    a = _fake_run(tmp_path, "cop", 0, [0.0, 1.0, 2.0])
    b = _fake_run(tmp_path, "cop", 1, [2.0, 3.0, 4.0])
    c = _fake_run(tmp_path, "base", 0, [1.0, 1.0, 1.0])
    g = group_curves([a, b, c], points=5)
    assert set(g) == {"cop", "base"} and g["cop"]["seeds"] == 2
    np.testing.assert_allclose(g["cop"]["steps"], np.linspace(200, 400, 5))
    np.testing.assert_allclose(g["cop"]["mean"], [1.0, 1.5, 2.0, 2.5, 3.0])
    np.testing.assert_allclose(g["cop"]["std"], 1.0)
    np.testing.assert_allclose(g["base"]["std"], 0.0)
    out = plot_runs([a, b, c], tmp_path / "curves.png")
    assert out.stat().st_size > 5000
    with pytest.raises(ValueError, match="metrics.jsonl"):
        plot_runs([tmp_path / "missing"], tmp_path / "x.png")


def test_resumed_iterations_replace_the_killed_ones(tmp_path):
    from copskin.rl.plot import load_curve

    d = _fake_run(tmp_path, "vec", 0, [5.0, 6.0, 7.0])
    with open(d / "metrics.jsonl", "a") as fh:  # killed after iteration 3, resumed from iteration 1
        fh.write("\n" + json.dumps({"iteration": 2, "env_steps": 300, "mean_reward": 1.0}) + "\n")
    s, v = load_curve(d)
    np.testing.assert_array_equal(s, [200, 300, 400])
    np.testing.assert_array_equal(v, [5.0, 1.0, 7.0])


def test_sweep_commands_and_skip(tmp_path, capsys):
    from copskin.cli import main
    from copskin.rl.sweep import sweep_commands

    cmds = sweep_commands("balance", ["cop", "vec"], [0, 1], str(tmp_path), ["--num-envs", "64"])
    assert [d.name for d, _ in cmds] == ["cop-gru-s0", "cop-gru-s1", "vec-gru-s0", "vec-gru-s1"]
    assert cmds[0][1][:4] == ["train", "--task", "balance", "--obs"]
    # a finished run is skipped, a partial one resumed
    done = tmp_path / "balance" / "cop-gru-s0"
    done.mkdir(parents=True)
    (done / "model_9.pt").write_bytes(b"")
    part = tmp_path / "balance" / "cop-gru-s1"
    part.mkdir(parents=True)
    (part / "model_3.pt").write_bytes(b"")
    assert main(["sweep", "--task", "balance", "--obs", "cop", "vec", "--seeds", "0", "1", "--iterations", "10",
                 "--out", str(tmp_path), "--print", "--", "--num-envs", "64"]) == 0
    lines = capsys.readouterr().out.splitlines()
    cmd = [x for x in lines if x.startswith("copskin")]
    assert cmd[0] == f"copskin train --resume {part} --iterations 6"
    assert cmd[1].endswith("--num-envs 64 --iterations 10") and "--obs vec --seed 0" in cmd[1]
    assert len(cmd) == 3


def test_cli_train_eval_plot(tmp_path, capsys):
    """The verbs end to end through ``copskin.cli.main`` (paper-size networks, tiny batch)."""
    from copskin.cli import main

    assert main(["train", "--task", "drop", "--obs", "vec", "--seed", "2", "--num-envs", "4", "--iterations", "3",
                 "--steps-per-env", "4", "--out", str(tmp_path), "--set", "episode_s=0.2"]) == 0
    run_dir = tmp_path / "drop" / "vec-gru-s2"
    assert (run_dir / "model_2.pt").exists()
    assert RunConfig.load(run_dir / "run.yaml").task_overrides == {"episode_s": 0.2}
    assert main(["eval", str(run_dir), "--trials", "2"]) == 0
    out = capsys.readouterr().out
    assert "time-to-fall" in out and "| vec |" in out
    assert main(["plot", str(run_dir), "--out", str(tmp_path / "c.png"), "--key", "mean_episode_length"]) == 0
    assert (tmp_path / "c.png").exists()
    assert list((run_dir / "git").glob("*.diff"))
    # the argument checks let the real thing through: resume, export
    assert main(["train", "--resume", str(run_dir), "--iterations", "1"]) == 0
    assert (run_dir / "model_3.pt").exists()
    assert main(["export", str(run_dir), "--steps", "5"]) == 0
    assert {"policy.onnx", "policy.pt", "policy.yaml"} <= {q.name for q in (run_dir / "export").iterdir()}
