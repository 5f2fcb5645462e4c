"""``python -m copskin.cli.tools.balance_controller [--trials N] [--kp KP] [--kd KD] [--noise STD]
[--train-only] [--set KEY=VALUE ...]``: the privileged scripted balance controller
(:class:`copskin.tasks.balance_control.BallController`: true ball state, no delay or noise) scored
on the paper's evaluation protocol, printed as a markdown table — how solvable the task is at all."""

from __future__ import annotations

import argparse

import torch

from copskin import tasks
from copskin.rl.protocol import EVAL_SEED_OFFSET, protocol_for, rollout, summarize
from copskin.tasks.balance_control import BallController

__all__ = ["evaluate", "main"]


def evaluate(trials: int = 10, kp: float = 3.0, kd: float = 0.8, seed: int = 0, noise: float = 0.0,
             balls: bool = True, **overrides) -> list[dict]:
    """Time-to-fall of the controller on the paper's protocol (one row per evaluation ball and
    ``overall``, :func:`copskin.rl.protocol.summarize`; ``balls=False`` skips them) plus a ``train``
    row on the randomized training ball; seeded like ``copskin eval``. ``overrides`` go to
    ``tasks.make``."""
    proto = protocol_for("balance", trials=trials)
    conds = [(c.name, c.group, c.overrides) for c in proto.conditions] if balls else []
    conds.append(("train", "train", {}))
    recs, groups = {}, {}
    for k, (name, group, over) in enumerate(conds):
        env = tasks.make("balance", num_envs=trials, obs="cop", seed=seed + EVAL_SEED_OFFSET + k,
                         **{**over, **overrides})
        r = rollout(BallController(env, kp=kp, kd=kd, noise=noise, seed=seed), env)
        recs[name] = {key: r[key].tolist() for key in ("time_s", "terminated", "diverged")}
        groups[name] = group
    return summarize("time_to_fall", recs, groups)


def main(argv=None) -> int:
    import yaml

    p = argparse.ArgumentParser(prog="python -m copskin.cli.tools.balance_controller",
                                description="The privileged scripted balance controller on the evaluation protocol")
    p.add_argument("--trials", type=int, default=10)
    p.add_argument("--kp", type=float, default=3.0)
    p.add_argument("--kd", type=float, default=0.8)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--noise", type=float, default=0.0, help="Gaussian action noise std (exploration)")
    p.add_argument("--train-only", action="store_true", help="only the randomized training ball")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="task config override (YAML value), e.g. --set joint_offset_targets=true")
    a = p.parse_args(argv)
    over = {}
    for kv in a.set:
        if "=" not in kv:
            raise SystemExit(f"--set: expected KEY=VALUE, got {kv!r}")
        k, v = kv.split("=", 1)
        over[k.strip()] = yaml.safe_load(v)
    torch.set_num_threads(1)
    rows = evaluate(a.trials, a.kp, a.kd, a.seed, a.noise, not a.train_only, **over)
    print(f"| privileged controller (kp {a.kp}, kd {a.kd}, noise {a.noise}) | " + " | ".join(r["condition"] for r in rows) + " |")
    print("|---" * (len(rows) + 1) + "|")
    print("| time-to-fall (s) | " + " | ".join(f"{r['time_to_fall_mean']:.2f} ± {r['time_to_fall_std']:.2f}"
                                              for r in rows) + " |")
    print("| fell | " + " | ".join(f"{r['fell']:.2f}" for r in rows) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
