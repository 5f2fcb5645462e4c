import csv
import json

import pytest
import torch

from copskin.rl.evaluate import evaluate_run, evaluate_runs, markdown_tables
from copskin.rl.protocol import Condition, Protocol, rollout, summarize


def test_rollout_outcomes_are_consistent(trained_run):
    from copskin.rl.runner import load_policy

    cfg, env, _, policy = load_policy(trained_run, num_envs=6, episode_s=1.0)
    r = rollout(policy, env)
    cap = env.max_episode_length
    assert bool((r["steps"] >= 1).all()) and bool((r["steps"] <= cap).all())
    assert torch.allclose(r["time_s"], r["steps"].double() * env.control_dt)
    # every first episode ended exactly one way
    ways = r["terminated"].long() + r["time_out"].long() + r["diverged"].long()
    assert ways.tolist() == [1] * 6
    assert bool((r["steps"][r["time_out"]] == cap).all())


def test_summary_rows_analytic():
    trials = {"a": {"time_s": [1.0, 3.0], "terminated": [True, False], "diverged": [False, False],
                    "success": [True, False]},
              "b": {"time_s": [2.0, 2.0], "terminated": [True, True], "diverged": [False, False],
                    "success": [True, True]}}
    rows = summarize("time_to_fall", trials, {"a": "balls", "b": "balls"})
    assert rows[0]["time_to_fall_mean"] == 2.0 and rows[0]["time_to_fall_std"] == 1.0 and rows[0]["fell"] == 0.5
    assert rows[2]["condition"] == "overall" and rows[2]["trials"] == 4
    assert rows[2]["time_to_fall_mean"] == 2.0 and rows[2]["fell"] == 0.75
    rows = summarize("success", trials, {"a": "nominal", "b": "ood"})
    assert rows[0]["success_rate"] == 0.5 and rows[0]["completion_mean"] == 1.0
    assert [r["condition"] for r in rows] == ["a", "b", "overall", "ood overall"]


def test_time_to_fall_tables_complete(trained_run, tmp_path):
    proto = Protocol("time_to_fall", [Condition("light", "balls", {"ball_mass": (0.02, 0.03)}),
                                      Condition("heavy", "balls", {"ball_mass": (0.05, 0.06)})], trials=3)
    res = evaluate_run(trained_run, protocol=proto)
    ev = trained_run / "eval"
    md = (ev / "tables.md").read_text()
    assert "| Representation | light | heavy | overall |" in md
    row = [line for line in md.splitlines() if line.startswith("| cop |")][0]
    assert row.count("±") == 3 and "–" not in row
    rows = list(csv.DictReader(open(ev / "results.csv")))
    assert [r["condition"] for r in rows] == ["light", "heavy", "overall"]
    data = json.loads((ev / "results.json").read_text())
    assert len(data["trials"]["light"]["time_s"]) == 3
    assert data["rows"][2]["time_to_fall_mean"] == pytest.approx(
        sum(data["trials"]["light"]["time_s"] + data["trials"]["heavy"]["time_s"]) / 6)
    assert res["rows"] == data["rows"]


def test_success_protocol_on_a_task_with_success(tmp_path, small):
    from copskin.rl.runner import train

    run_dir = train(small(task="catch", iterations=1), out=tmp_path, console=False)["run_dir"]
    proto = Protocol("success", [Condition("low", "nominal", {"drop_height": 0.01}),
                                 Condition("high", "nominal", {"drop_height": 0.03}),
                                 Condition("ood/low", "ood", {"drop_height": 0.05})], trials=3)
    res = evaluate_run(run_dir, protocol=proto)
    by = {r["condition"]: r for r in res["rows"]}
    assert set(by) == {"low", "high", "ood/low", "overall", "ood overall"}
    # a ball dropped onto the palm comes to rest on it: the task's success() fires
    assert by["low"]["success_rate"] == 1.0 and by["low"]["completion_mean"] > 0.25
    md = markdown_tables([res])
    assert "| Representation | low | high | overall | ood overall |" in md
    assert "completion time" in md


def test_eval_pools_seeds(trained_run, tmp_path, small):
    """Two seeds of one representation pool into one row of the combined table."""
    from copskin.rl.runner import train

    other = train(small(seed=1, iterations=1), out=tmp_path, console=False)["run_dir"]
    pooled, md = evaluate_runs([trained_run, other], trials=2, out=tmp_path / "tables")
    assert len(pooled) == 1 and pooled[0]["rows"][-1]["trials"] == 4
    assert (tmp_path / "tables" / "eval.md").read_text() == md


@pytest.mark.parametrize("arch", ["gru", "mlp"])
def test_export_parity(arch, trained_run, tmp_path, small):
    import yaml

    from copskin.rl.export import export_run
    from copskin.rl.runner import train

    run_dir = trained_run if arch == "gru" else train(small(arch="mlp", history=3, iterations=1), out=tmp_path,
                                                      console=False)["run_dir"]
    res = export_run(run_dir, out=tmp_path / f"export_{arch}", steps=50)
    p = res["parity"]
    assert p["ok"] and p["episodes"] >= 2  # a reset inside the recording (2 s episodes, 40 steps)
    for k in ("jit_actions", "onnx_actions", "jit_hidden", "onnx_hidden"):
        assert p[k] <= 1e-5
    assert {"policy.pt", "policy.onnx", "policy.yaml", "parity.json"} <= set(res["files"])
    side = yaml.safe_load((res["dir"] / "policy.yaml").read_text())
    assert side["control"]["rate_hz"] == pytest.approx(20.0)
    assert side["action"]["scale_rad"] == 0.05 and side["action"]["ema_alpha"] == 0.5
    assert side["observation"]["modules"] == ["palm_1", "palm_2", "palm_3"]
    D = 50 * (3 if arch == "mlp" else 1)
    assert side["observation"]["dim"] == D == len(side["observation"]["layout"])
    if arch == "mlp":
        assert side["observation"]["layout"][0] == "t-2/q/index_0"


def test_eval_of_a_shipped_policy_leaves_its_committed_eval(tmp_path, monkeypatch):
    """``copskin eval policies/<task>/<obs>`` writes under eval_out/ (or --out), never over the
    shipped ``eval/`` that docs and tests cite; a training run still writes ``<run>/eval/``."""
    import shutil
    from pathlib import Path

    from copskin.rl.evaluate import is_shipped, results_dir

    src = Path(__file__).resolve().parents[2] / "policies" / "balance" / "base"
    shipped = tmp_path / "policies" / "balance" / "base"
    shutil.copytree(src, shipped)
    before = {p.name: p.read_bytes() for p in (shipped / "eval").iterdir()}
    monkeypatch.chdir(tmp_path)
    assert is_shipped(shipped) and results_dir(shipped) == Path("eval_out") / "balance" / "base"
    proto = Protocol("time_to_fall", [Condition("tennis", "balls", {"ball": "tennis", "eval_cap_s": 0.2})], trials=2)
    res = evaluate_run(shipped, protocol=proto, overrides={"eval_cap_s": 0.2})
    assert {p.name: p.read_bytes() for p in (shipped / "eval").iterdir()} == before
    data = json.loads((tmp_path / "eval_out" / "balance" / "base" / "results.json").read_text())
    assert data["rows"] == res["rows"] and len(data["trials"]["tennis"]["time_s"]) == 2
    evaluate_run(shipped, protocol=proto, overrides={"eval_cap_s": 0.2}, out=tmp_path / "mine")
    assert (tmp_path / "mine" / "balance" / "base" / "tables.md").is_file()
    assert not is_shipped(tmp_path) and results_dir(tmp_path / "run") == tmp_path / "run" / "eval"
    assert results_dir(tmp_path / "runs" / "balance" / "cop-gru-s0", "o") == Path("o") / "balance" / "cop-gru-s0"
