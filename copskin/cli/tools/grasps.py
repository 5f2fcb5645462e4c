"""``python -m copskin.cli.tools.grasps [--shapes ...] [--n 64] [--out FILE]``: search the
insertion grasps (:func:`copskin.tasks.grasp.find_grasp`), replay each
(:func:`~copskin.tasks.grasp.verify_grasp`) and store them (by default in
``copskin/tasks/data/insertion_grasps.yaml``, which :func:`~copskin.tasks.grasp.load_grasps` reads)."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from copskin.tasks import shapes as S
from copskin.tasks.grasp import GRASP_FILE, WorstCase, find_grasp, save_grasps, verify_grasp
from copskin.tasks.insertion_scene import InsertionSceneConfig

__all__ = ["main"]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m copskin.cli.tools.grasps",
                                 description="search the insertion grasps and store them")
    ap.add_argument("--shapes", nargs="*", default=list(S.SHAPES))
    ap.add_argument("--n", type=int, default=64)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--nthread", type=int, default=2)
    ap.add_argument("--out", type=Path, default=GRASP_FILE)
    args = ap.parse_args(argv)
    cfg, worst = InsertionSceneConfig(), WorstCase()
    grasps = {}
    for s in args.shapes:
        g = find_grasp(s, cfg, worst, n=args.n, rounds=args.rounds, seed=args.seed, nthread=args.nthread)
        d = verify_grasp(g, cfg, worst, yaws=np.linspace(0, 2 * math.pi, 4, endpoint=False))
        print(f"{s}: drift {1e3 * g.drift:.2f} mm in the search, replay {np.round(1e3 * d, 2)} mm, "
              f"contacts {g.contacts}")
        grasps[s] = g
    path = save_grasps(grasps, cfg, worst, args.out, meta={"n": args.n, "rounds": args.rounds, "seed": args.seed})
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
