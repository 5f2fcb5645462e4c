"""rl on the real insertion task: a short run, the protocol's conditions and tables."""

import json
import math

import pytest


def _short_run(tmp_path, small):
    from copskin.rl.runner import train

    cfg = small(task="insertion", num_envs=4, iterations=1, num_steps_per_env=16,
                task_overrides={"shape": "all", "episode_s": 1.0, "eval_cap_s": 1.0})
    return train(cfg, out=tmp_path, console=False)


def test_short_insertion_run_and_conditions(tmp_path, small, capsys):
    from copskin.rl.evaluate import evaluate_run, markdown_tables
    from copskin.rl.config import RunConfig
    from copskin.rl.protocol import Protocol, protocol_for

    res = _short_run(tmp_path, small)
    rows = [json.loads(x) for x in (res["run_dir"] / "metrics.jsonl").read_text().splitlines()]
    assert rows[0]["env_steps"] == 64 and all(math.isfinite(v) for v in rows[0]["loss"].values())
    # the paper's protocol: 6 shapes x 4 groups, every condition capped at eval_cap_s (30 s), not
    # the 10 s training episode; the seeds of the first three groups keep their condition index
    full = protocol_for("insertion")
    assert len(full.conditions) == 24 and full.trials == 10 and full.eval_cap_s == 30.0
    assert [c.group for c in full.conditions] == ["nominal"] * 6 + ["ood"] * 6 + ["masked"] * 6 + ["roundtrip"] * 6
    assert all(c.overrides["episode_s"] == 30.0 for c in full.conditions)
    by_name = {c.name: c.overrides for c in full.conditions}
    assert by_name["masked/circle"] == {"shape": "circle", "taxel_mask": 0.4, "episode_s": 30.0}
    assert by_name["roundtrip/circle"] == {"shape": "circle", "round_trip": True, "episode_s": 30.0}
    assert by_name["ood/circle"] == {"shape": "circle", "init": "ood", "episode_s": 30.0}
    assert [c.name for c in full.conditions][6] == "ood/" + full.conditions[0].name
    # the cap follows the run's task config (task_overrides, copskin eval --set) and is validated
    assert protocol_for("insertion", task_overrides={"eval_cap_s": 40}).conditions[5].overrides["episode_s"] == 40.0
    with pytest.raises(ValueError, match="eval_cap_s"):
        protocol_for("insertion", task_overrides={"eval_cap_s": 0.0})
    # the four groups on one shape, capped at the run's eval_cap_s = 1 s (an untrained policy
    # does not insert in 1 s)
    run_proto = protocol_for("insertion", task_overrides=RunConfig.load(res["run_dir"] / "run.yaml").task_overrides)
    assert run_proto.eval_cap_s == 1.0
    proto = Protocol("success", [c for c in run_proto.conditions if c.name.endswith("circle")], trials=2,
                     eval_cap_s=run_proto.eval_cap_s)
    ev = evaluate_run(res["run_dir"], protocol=proto)
    by = {r["condition"]: r for r in ev["rows"]}
    assert set(by) == {"circle", "ood/circle", "masked/circle", "roundtrip/circle", "overall", "ood overall",
                       "masked overall", "roundtrip overall"}
    for r in ev["rows"]:
        assert r["trials"] == 2 and r["success_rate"] == 0.0 and math.isnan(r["completion_mean"])
    for rec in ev["trials"].values():  # no first episode outlives the 1 s cap (20 control steps)
        assert max(rec["steps"]) <= 20 and max(rec["time_s"]) <= 1.0 + 1e-9
    saved = json.loads((res["run_dir"] / "eval" / "results.json").read_text())
    assert saved["eval_cap_s"] == 1.0 and saved["conditions"]["roundtrip/circle"]["round_trip"] is True
    md = markdown_tables([ev])
    assert "| Representation | circle | overall | ood overall | masked overall | roundtrip overall |" in md
    assert "| cop | 0.00 | 0.00 | 0.00 | 0.00 | 0.00 |" in md
    assert "episode cap 1 s (eval_cap_s)" in md
    # copskin eval --set: a bad cap is a usage error naming the field, before any rollout
    from copskin.cli import main

    assert main(["eval", str(res["run_dir"]), "--set", "eval_cap_s=-1"]) == 2
    assert "eval_cap_s" in capsys.readouterr().err


@pytest.mark.slow
def test_full_insertion_protocol(tmp_path, small):
    from copskin.rl.evaluate import evaluate_run

    res = _short_run(tmp_path, small)
    ev = evaluate_run(res["run_dir"], trials=1)
    assert len(ev["rows"]) == 24 + 4 and ev["eval_cap_s"] == 1.0
    assert (res["run_dir"] / "eval" / "tables.md").read_text().count("| cop |") == 2
