"""Cost of one PPO iteration on the CPU preset: GRU 256 (paper) vs GRU 128 vs MLP-on-history.

    PYTHONPATH=. python benchmarks/rl_iteration.py [--task drop|balance] [--iterations 4] [--envs 128]

Trains each network for a few iterations on the same task and prints the median collection
and learning time per iteration, env steps/s, and the ratio to the paper's GRU 256 (the
baseline, measured in the same process). ``drop`` is the tasks suite's ball-drop task (the
hand model with three palm sensors); ``balance`` the ball-balancing task when available.
One MuJoCo thread + one torch thread.
"""

import argparse
import json
import statistics
import sys
import tempfile
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "rl"))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--task", default="drop")
    ap.add_argument("--iterations", type=int, default=4)
    ap.add_argument("--envs", type=int, default=128)
    a = ap.parse_args()
    torch.set_num_threads(1)
    if a.task == "drop":
        import conftest  # noqa: F401  registers the drop task
    from copskin.rl.config import preset
    from copskin.rl.runner import train

    variants = {"gru256 (paper)": dict(arch="gru"), "gru128": dict(arch="gru", rnn=128),
                "mlp5 [512,256,128]": dict(arch="mlp", history=5)}
    res = {}
    for name, v in variants.items():
        cfg = preset("cpu", task=a.task, obs="cop", arch=v["arch"], history=v.get("history"), num_envs=a.envs,
                     iterations=a.iterations, save_interval=1000, num_steps_per_env=16)
        if "rnn" in v:
            cfg.actor.rnn_hidden_dim = cfg.critic.rnn_hidden_dim = v["rnn"]
        with tempfile.TemporaryDirectory() as d:
            r = train(cfg, run_dir=Path(d) / "run", console=False)
            rows = [json.loads(x) for x in (r["run_dir"] / "metrics.jsonl").read_text().splitlines()][1:]
        c = statistics.median(x["collect_s"] for x in rows)
        lt = statistics.median(x["learn_s"] for x in rows)
        res[name] = (c, lt, a.envs * 16 / (c + lt))
    base = res["gru256 (paper)"]
    print(f"task {a.task}, {a.envs} envs x 16 steps, median of {a.iterations - 1} iterations")
    print(f"{'network':22s} {'collect s':>10s} {'learn s':>9s} {'steps/s':>9s} {'time ratio':>11s}")
    for name, (c, lt, sps) in res.items():
        print(f"{name:22s} {c:10.3f} {lt:9.3f} {sps:9.0f} {(c + lt) / (base[0] + base[1]):11.2f}")


if __name__ == "__main__":
    main()
