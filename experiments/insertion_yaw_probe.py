"""How far the held peg turns about its axis under one joint's constant action (docs/results.md).

    python experiments/insertion_yaw_probe.py [--shape square] [--steps 30]

Two environments per joint (action +1 and −1 on that joint, 0 elsewhere), randomization off,
the peg aligned; per environment the range of the peg's yaw change (rad) over the steps while
it is held (≥ 2 tip pads) and the episode runs. A turn that large is the in-hand rotation a
policy could use; the tilt of the peg also moves the yaw of its x axis, so large values are an
upper bound.
"""

from __future__ import annotations

import argparse
import math

import torch


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--shape", default="square")
    p.add_argument("--steps", type=int, default=30)
    a = p.parse_args(argv)
    torch.set_num_threads(1)
    from copskin import tasks
    from copskin.robot.hand_data import JOINT_NAMES

    env = tasks.make("insertion", 32, "cop", 0, shape=a.shape, nthread=1, randomize=False)
    env.reset()
    y0 = env.peg_yaw().clone()
    act = torch.zeros(32, 16)
    for j in range(16):
        act[2 * j, j], act[2 * j + 1, j] = 1.0, -1.0
    alive = torch.ones(32, dtype=torch.bool)
    lo, hi = torch.zeros(32, dtype=torch.float64), torch.zeros(32, dtype=torch.float64)
    for _ in range(a.steps):
        _, _, dones, _ = env.step(act * alive[:, None])
        alive &= ~dones.bool()
        dy = torch.remainder(env.peg_yaw() - y0 + math.pi, 2 * math.pi) - math.pi
        ok = alive & env.held()
        lo, hi = torch.where(ok, torch.minimum(lo, dy), lo), torch.where(ok, torch.maximum(hi, dy), hi)
    for j, name in enumerate(JOINT_NAMES):
        cells = [f"{'+-'[s]}1: [{lo[2 * j + s]:+.2f}, {hi[2 * j + s]:+.2f}]" for s in range(2)]
        print(f"{name:10s} " + "   ".join(cells))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
