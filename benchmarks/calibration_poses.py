"""Calibration against the elastic-layer response at one pose and at several poses, over
collection seeds: the spread of the issue's check (median / p95 orientation error) that one
recording cannot show.

Each seed is a fresh simulated collection (other contacts, hidden rotations and noise draws) of
``--samples`` MuJoCo presses (``copskin.calibration.collect``, kernel readings, 2 mN·m torque
and 5 mN reading noise), fitted with the default fit (with and without the tare correction).
Prints one row per module × poses × seed and the median over seeds.

    PYTHONPATH=. python benchmarks/calibration_poses.py [--modules index_tip index_middle] [--seeds 0 1 2 3]
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np
import torch


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--modules", nargs="+", default=["index_tip", "index_middle"])
    ap.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2, 3])
    ap.add_argument("--samples", type=int, default=2400)
    args = ap.parse_args()
    torch.set_num_threads(1)
    from copskin.calibration.collect import MULTI_POSES, CollectConfig, collect
    from copskin.calibration.orientation import FitConfig, fit_orientations, orientation_errors_deg
    from copskin.calibration.problem import prepare

    print("module        poses  seed | median  p95 (deg) | without tare correction | collect s  fit s")
    summary: dict = {}
    for module in args.modules:
        for name, poses in (("1", None), (str(len(MULTI_POSES)), MULTI_POSES)):
            for seed in args.seeds:
                t0 = time.perf_counter()
                col = collect(CollectConfig(module=module, samples=args.samples, seed=seed, poses=poses))
                t1 = time.perf_counter()
                out = []
                for tare in (True, False):
                    with warnings.catch_warnings():
                        warnings.simplefilter("ignore")
                        res = fit_orientations(prepare(col.recording), FitConfig(tare_correction=tare))
                    e = orientation_errors_deg(res.rotations, col.true_rotations)
                    out.append((float(np.median(e)), float(np.percentile(e, 95))))
                summary.setdefault((module, name), []).append(out[0])
                print(f"{module:13s} {name:>5s} {seed:5d} | {out[0][0]:6.3f} {out[0][1]:5.3f}       | "
                      f"{out[1][0]:6.3f} {out[1][1]:5.3f}           | {t1 - t0:8.1f} {time.perf_counter() - t1:6.1f}",
                      flush=True)
    print("\nmedian over seeds (with the tare correction): median / p95 (deg), worst seed's median")
    for (module, name), v in summary.items():
        a = np.array(v)
        print(f"{module:13s} {name:>5s} poses: {np.median(a[:, 0]):.3f} / {np.median(a[:, 1]):.3f}, "
              f"worst {a[:, 0].max():.3f}")


if __name__ == "__main__":
    main()
