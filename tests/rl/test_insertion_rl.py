"""rl on the real insertion task: a short run, the protocol's conditions and tables."""

import json
import math

import pytest


def _short_run(tmp_path, small):
    from copskin.rl.runner import train

    cfg = small(task="insertion", num_envs=4, iterations=1, num_steps_per_env=16,
                task_overrides={"shape": "all", "episode_s": 1.0})
    return train(cfg, out=tmp_path, console=False)


def test_short_insertion_run_and_conditions(tmp_path, small):
    from copskin.rl.evaluate import evaluate_run, markdown_tables
    from copskin.rl.protocol import Condition, Protocol, protocol_for

    res = _short_run(tmp_path, small)
    rows = [json.loads(x) for x in (res["run_dir"] / "metrics.jsonl").read_text().splitlines()]
    assert rows[0]["env_steps"] == 64 and all(math.isfinite(v) for v in rows[0]["loss"].values())
    full = protocol_for("insertion")
    assert len(full.conditions) == 18 and full.trials == 10
    assert {c.group for c in full.conditions} == {"nominal", "ood", "masked"}
    assert [c.overrides for c in full.conditions if c.name == "masked/circle"] == [{"shape": "circle", "taxel_mask": 0.4}]
    # the three groups on one shape, 1 s episodes (an untrained policy does not insert in 1 s)
    proto = Protocol("success", [c for c in full.conditions if c.name.endswith("circle")], trials=2)
    ev = evaluate_run(res["run_dir"], protocol=proto)
    by = {r["condition"]: r for r in ev["rows"]}
    assert set(by) == {"circle", "ood/circle", "masked/circle", "overall", "ood overall", "masked overall"}
    for r in ev["rows"]:
        assert r["trials"] == 2 and r["success_rate"] == 0.0 and math.isnan(r["completion_mean"])
    md = markdown_tables([ev])
    assert "| Representation | circle | overall | ood overall | masked overall |" in md
    assert "| cop | 0.00 | 0.00 | 0.00 | 0.00 |" in md


@pytest.mark.slow
def test_full_insertion_protocol(tmp_path, small):
    from copskin.rl.evaluate import evaluate_run

    res = _short_run(tmp_path, small)
    ev = evaluate_run(res["run_dir"], trials=1)
    assert len(ev["rows"]) == 18 + 3
    assert (res["run_dir"] / "eval" / "tables.md").read_text().count("| cop |") == 2
