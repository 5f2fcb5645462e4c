import pytest


def test_compare_zero_and_untrained(trained_run):
    from copskin.rl.checks import compare, improved

    res = compare(trained_run, trials=4, episode_s=1.0)
    assert set(res) == {"trained", "untrained", "zero"}
    for r in res.values():
        assert 0 < r["duration_s"] <= 1.0 and 0 <= r["terminated"] <= 1
    # improved() is the margin test: a margin larger than the whole episode cannot pass
    assert not improved(res, margin=1.01)
    assert improved({"trained": {"duration_s": 3.0}, "untrained": {"duration_s": 1.0},
                     "zero": {"duration_s": 1.5}}, margin=1.5)
    assert not improved({"trained": {"duration_s": 3.0}, "untrained": {"duration_s": 1.0},
                         "zero": {"duration_s": 1.6}}, margin=1.5)


def test_demo_stage_runs_on_a_real_task(tmp_path):
    from rich.console import Console

    from copskin.cli.demo.short_training import demo_stage

    console = Console(record=True, width=100)
    out = demo_stage(tmp_path, console, task="drop", iterations=2, num_envs=8, trials=2, num_steps_per_env=8)
    text = console.export_text()
    assert "trained vs untrained vs zero action" in text and "time-to-fall" in text
    assert out["iterations"] == 2 and out["env_steps"] == 128 and len(out["eval_rows"]) == 2
    import json

    json.dumps(out)  # the demo's summary.json takes it as is
