"""Latency of the deployment loop on the emulated hand, whole-hand XELA stream at 100 Hz.

Trains a tiny balance policy for one iteration, exports it, and runs ``copskin deploy``'s loop
for ``--steps`` ticks at 20 Hz against the in-process emulator (MuJoCo hand + probe, 368-taxel
frames over loopback). Prints per tick: compute (hand read → command: observation, CoP of the
four fingertips, ONNX policy, action pipeline, safety) and frame arrival → command (adds the
frame's wait for the tick, up to one 10 ms frame period), median and p99; the baseline in the
same process is the policy call alone.

    PYTHONPATH=. python benchmarks/deploy_latency.py --steps 400
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
import torch


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=400)
    args = ap.parse_args()
    torch.set_num_threads(1)
    from copskin.cli import main as cli
    from copskin.hardware.deploy import Policy
    from copskin.rl.config import preset
    from copskin.rl.export import export_run
    from copskin.rl.runner import train

    out = Path(tempfile.mkdtemp(prefix="deploy_bench."))
    cfg = preset("cpu", task="balance", obs="cop", arch="gru", num_envs=4, iterations=1, save_interval=1,
                 num_steps_per_env=4)
    run_dir = train(cfg, out=out, console=False)["run_dir"]
    exp = export_run(run_dir, out=out / "export", steps=10)["dir"]
    pol = Policy(exp / "policy.onnx")
    obs = np.zeros(56, np.float32)
    times = []
    for _ in range(500):
        t0 = time.perf_counter()
        pol.act(obs)
        times.append(time.perf_counter() - t0)
    print(f"baseline: policy call alone (the CPU preset's network, ONNX Runtime): "
          f"median {statistics.median(times) * 1e3:.3f} ms, p99 {np.percentile(times, 99) * 1e3:.3f} ms")
    cli(["deploy", "--policy", str(exp / "policy.onnx"), "--hand", "emulator", "--steps", str(args.steps)])


if __name__ == "__main__":
    main()
