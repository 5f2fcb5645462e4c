"""rl on the real ball-balancing task: a short run, the protocol, and the learning check."""

import json
import math

import pytest
import torch

#: the easy variant of the learning check: a light ball starting near the plate centre, no joint
#: offsets, the hand rolled by a consistent 0.02 ± 0.005 rad (the plate tilts the same way every
#: episode: holding still drops the ball in ≈ 1 s, a learnable counter-tilt keeps it longer),
#: 4 s episodes; every other randomization, noise and delay of the task stays on
EASY = {"ball_mass": [0.05, 0.06], "ball_offset_scale": 0.05, "hand_tilt": 0.005, "hand_tilt_bias": [0.02, 0.0],
        "joint_offset": 0.0, "episode_s": 4.0}


def _easy_cfg(small, iterations, **kw):
    cfg = small(task="balance", num_envs=64, iterations=iterations, save_interval=10, num_steps_per_env=16,
                task_overrides=dict(EASY), **kw)
    for m in (cfg.actor, cfg.critic):
        m.rnn_hidden_dim, m.hidden_dims = 64, (64, 64)
    return cfg


def test_short_balance_run_and_protocol(tmp_path, small):
    from copskin.rl.evaluate import evaluate_run
    from copskin.rl.runner import train

    res = train(small(task="balance", num_envs=8, iterations=2, num_steps_per_env=16), out=tmp_path, console=False)
    rows = [json.loads(x) for x in (res["run_dir"] / "metrics.jsonl").read_text().splitlines()]
    assert [r["env_steps"] for r in rows] == [128, 256]
    assert all(math.isfinite(v) for r in rows for v in r["loss"].values())
    # balls fall within the first second: finished episodes report the task's time-to-fall
    assert any("episode/time_to_fall_s" in r["episode"] for r in rows)
    ev = evaluate_run(res["run_dir"], trials=1)
    names = [r["condition"] for r in ev["rows"]]
    assert names == ["tennis", "baseball", "moon", "field_hockey", "overall"]
    md = (res["run_dir"] / "eval" / "tables.md").read_text()
    row = [line for line in md.splitlines() if line.startswith("| cop |")][0]
    assert row.count("±") == len(names)
    for r in ev["rows"]:
        assert 0 < r["time_to_fall_mean"] <= 20.0


def test_easy_variant_check_runs_short(tmp_path, small):
    """The learning check's path at toy length (the check itself is slow, below): the easy
    variant trains, its checkpoint and the untrained and zero-action policies roll out on the
    same seeded episodes, and holding still drops the ball on the tilted plate in about a second
    (measured 0.99-1.03 s on 16 episodes; it is the baseline the trained policy must beat)."""
    from copskin.rl.checks import compare, improved
    from copskin.rl.runner import train

    cfg = _easy_cfg(small, 2)
    cfg.num_envs = 16
    res = train(cfg, out=tmp_path, console=False)
    cmp = compare(res["run_dir"], trials=4, checkpoint=res["run_dir"] / "model_1.pt")
    assert set(cmp) == {"trained", "untrained", "zero"}
    for r in cmp.values():
        assert 0 < r["duration_s"] <= EASY["episode_s"] and 0 <= r["terminated"] <= 1
    # measured 0.93 s on these 4 episodes; on a level hand holding still lasts ≈ 1.36 s (docs/rl.md)
    assert 0.7 < cmp["zero"]["duration_s"] < 1.2, cmp
    assert cmp["zero"]["terminated"] == 1.0  # every ball falls: none reaches the 4 s cap
    assert improved(cmp, margin=-EASY["episode_s"]) and not improved(cmp, margin=EASY["episode_s"])


@pytest.mark.slow
def test_easy_variant_learns_over_untrained_and_zero_action(tmp_path, small):
    """60 iterations (≈ 61 k env steps; slow: about a minute on two cores) beat both the
    untrained policy and holding still by ≥ 0.2 s of deterministic time-to-fall on 16 seeded
    evaluation episodes. Measured on the balance physics of 10 ms × 5 substeps (seeds 0 / 1 / 2):
    untrained 0.83 / 0.84 / 0.88 s, zero action 0.99 / 1.01 / 1.03 s; trained 1.43 / 1.59 /
    1.40 s after 61 iterations (margins +0.44 / +0.58 / +0.36 s), 1.18 / 1.44 / 1.32 s after 41
    (+0.19 / +0.44 / +0.29 s, too close to the margin; the old 5 ms × 10 physics gave +0.32 /
    +0.38 / +0.39 s there)."""
    from copskin.rl.checks import compare, improved
    from copskin.rl.runner import train

    # two MuJoCo threads: each simulation steps on its own, so the numbers are those of one thread
    # (checked: identical metrics), in about half the physics wall time on a two-core machine
    res = train(_easy_cfg(small, 61, nthread=2), out=tmp_path, console=False)
    cmp = compare(res["run_dir"], trials=16, checkpoint=res["run_dir"] / "model_60.pt")
    print(cmp)
    assert improved(cmp, margin=0.2), cmp
    assert not improved(cmp, margin=5.0)  # the margin test itself is not vacuous


def test_policy_demo_compares_with_zero_action_on_the_same_seeds(tmp_path, small):
    """The demo's rollouts: zero action gives the same episodes twice (seeded), a fall time is
    the last recorded step (distances stop there) and never beyond the cap."""
    import numpy as np

    from copskin.cli.demo.shipped_policy import compare_rollouts
    from copskin.rl.runner import train

    res = train(small(task="balance", num_envs=8, iterations=1, num_steps_per_env=8), out=tmp_path, console=False)
    a = compare_rollouts(res["run_dir"], episodes=3, seconds=1.5)
    b = compare_rollouts(res["run_dir"], episodes=3, seconds=1.5)
    assert np.array_equal(a["zero"]["time_to_fall_s"], b["zero"]["time_to_fall_s"])
    for name in ("policy", "zero"):
        t, d = a[name]["time_to_fall_s"], a[name]["distance_m"]
        assert np.all((t > 0) & (t <= 1.5))
        steps = np.isfinite(d).sum(0)  # recorded steps per episode
        fell = t < 1.5
        assert np.allclose(steps[fell] + 1, np.round(t[fell] / a[name]["dt"]))
