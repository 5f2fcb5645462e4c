"""The learning stage of ``copskin demo``: a very short PPO run and an evaluation table.

Trains the paper's recurrent asymmetric actor-critic (GRU → MLP, rsl-rl PPO, the paper's
hyper-parameters; smaller network and batch so it fits in about a minute on two cores) on the
ball-balancing task with the CoP representation, then evaluates the trained, an untrained
and a zero-action policy on the same seeded environments (:func:`copskin.rl.checks.compare`)
and runs the paper's time-to-fall protocol for a few trials per evaluation ball. A minute of
training is far from a trained policy: the table shows the machinery, not the paper's result
(``docs/rl.md`` has the real experiment).
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["demo_stage", "demo_config"]


def demo_config(task: str = "balance", iterations: int = 8, num_envs: int = 32, **overrides):
    """The demo's run config: the CPU preset scaled down (GRU 64, MLP [64, 64])."""
    from copskin.rl.config import preset

    cfg = preset("cpu", task=task, obs="cop", arch="gru", seed=0, num_envs=num_envs, iterations=iterations,
                 save_interval=max(iterations, 1), **overrides)
    for m in (cfg.actor, cfg.critic):
        m.rnn_hidden_dim = 64
        m.hidden_dims = (64, 64)
    return cfg


def demo_stage(out_dir, console, task: str = "balance", iterations: int = 8, num_envs: int = 32,
               trials: int = 4, **overrides) -> dict:
    """Train (``out_dir/runs``), compare, evaluate; print rich tables; return a JSON-ready
    summary ``{"run_dir", "iterations", "env_steps", "wall_s", "compare", "eval_rows"}``."""
    from rich.markdown import Markdown
    from rich.table import Table

    from copskin.rl.checks import compare
    from copskin.rl.evaluate import evaluate_run, markdown_tables
    from copskin.rl.runner import checkpoints, train

    out_dir = Path(out_dir)
    cfg = demo_config(task, iterations, num_envs, **overrides)
    run_dir = out_dir / "runs" / task.split(":")[-1] / cfg.name
    if checkpoints(run_dir):
        import shutil

        shutil.rmtree(run_dir)  # the demo's own scratch run, rebuilt every time
    res = train(cfg, run_dir=run_dir, console=console)
    last = res["last"] or {}
    console.print(f"trained {res['iteration'] + 1} iterations, {res['env_steps']} env steps in "
                  f"{last.get('wall_s', 0):.0f} s ({last.get('fps', 0):.0f} steps/s at the last iteration)")
    cmp = compare(run_dir, trials=trials * 2)
    t = Table(title=f"{task}: trained vs untrained vs zero action ({trials * 2} trials each)")
    for c in ("policy", "mean episode (s)", "ended by task", "mean return"):
        t.add_column(c, justify="right" if c != "policy" else "left")
    for name, r in cmp.items():
        t.add_row(name, f"{r['duration_s']:.2f}", f"{100 * r['terminated']:.0f} %", f"{r['return']:.2f}")
    console.print(t)
    ev = evaluate_run(run_dir, trials=trials)
    console.print(Markdown(markdown_tables([ev])))
    return {"run_dir": str(run_dir), "iterations": res["iteration"] + 1, "env_steps": res["env_steps"],
            "wall_s": last.get("wall_s"), "compare": cmp, "eval_rows": ev["rows"]}
