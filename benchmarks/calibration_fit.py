"""Orientation-fit benchmark: fit time for 2400 samples × 100 steps, and the orientation
error against the number of steps and against the noise level.

Data: :func:`copskin.calibration.synthetic.synthetic_recording` (no MuJoCo stepping; exact
hand-model Jacobians), hidden offsets up to 30°, on the index tip. Two responses: the
mapping's own (``mapping``: the fit's best case) and the elastic-layer kernel (``kernel``:
an independent response). Times are medians of ``--repeats`` runs on one torch thread; the
ratio column is against the paper's recipe (100 Adam steps, 1 round, no joint refinement) in
the same process. ``joint``: Levenberg–Marquardt iterations of the errors-in-variables
refinement (the default fit: 100 steps, 1 round, joint 30).

    PYTHONPATH=. python benchmarks/calibration_fit.py [--module index_tip] [--repeats 3]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--module", default="index_tip")
    ap.add_argument("--samples", type=int, default=2400)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    torch.set_num_threads(1)
    from copskin.calibration.orientation import FitConfig, fit_orientations, orientation_errors_deg
    from copskin.calibration.problem import prepare
    from copskin.calibration.synthetic import synthetic_recording

    def run(response, data_tau_noise, data_taxel_noise, **cfg):
        # frames are classed by the largest taxel norm: the contact threshold must clear the noise
        prep = {"contact_threshold": 0.1} if data_taxel_noise > 0.015 else {}
        rec, Rt, kin = synthetic_recording(args.module, T=args.samples, idle=100, response=response,
                                           tau_noise=data_tau_noise, taxel_noise=data_taxel_noise)
        prob = prepare(rec, kinematics=kin, **prep)
        times, cpu, res = [], [], None
        for _ in range(args.repeats):
            t0, c0 = time.perf_counter(), time.process_time()
            res = fit_orientations(prob, FitConfig(**cfg))
            times.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
        e = orientation_errors_deg(res.rotations, Rt)
        run.cpu = float(np.median(cpu))
        return float(np.median(times)), e, res

    # warm-up: the first fits in a process run slower (allocator, thread pools); measured 0.98 s
    # for a fit that takes 0.56 s later in the same process, so two are discarded
    for _ in range(2):
        run("mapping", 0.002, 0.005, steps=100, rounds=1, joint=0)
    rows = [("mapping", 0.002, 0.005, s, r, 0) for s, r in ((25, 1), (50, 1), (100, 1), (200, 1), (100, 3))]
    rows += [("mapping", 0.002, 0.005, 100, 1, j) for j in (2, 5, 10, 30)]
    rows += [("mapping", tn, xn, 100, 1, 30) for tn, xn in ((0.0, 0.0), (0.001, 0.0025), (0.005, 0.005),
                                                           (0.002, 0.01), (0.002, 0.02), (0.005, 0.02))]
    rows += [("kernel", 0.002, 0.005, 100, 1, 0), ("kernel", 0.002, 0.005, 100, 1, 30)]
    out = []
    for resp, tn, xn, steps, rounds, joint in rows:
        extra = {} if tn > 0 else {"tau_noise": 1e-4, "taxel_noise": 1e-4}  # noise-free: any small weights
        t, e, res = run(resp, tn, xn, steps=steps, rounds=rounds, joint=joint, **extra)
        out.append(((resp, tn, xn, steps, rounds, joint), t, run.cpu, e, res))
    base = next(t for key, t, *_ in out if key == ("mapping", 0.002, 0.005, 100, 1, 0))
    print(f"{args.module}, {args.samples} samples; ratio: wall time against the paper's recipe (100 Adam steps, "
          f"1 round, no joint refinement, mapping readings) measured in this table ({base:.3f} s wall, median of "
          f"{args.repeats})")
    print("response  tau_noise  taxel_noise  steps rounds joint |  wall s  cpu s  ratio | median  p95   max (deg) | rms before→after (mN·m)")
    for (resp, tn, xn, steps, rounds, joint), t, cpu, e, res in out:
        print(f"{resp:8s}  {tn:9.3f}  {xn:11.4f}  {steps:5d} {rounds:6d} {joint:5d} | {t:7.3f} {cpu:6.3f} "
              f"{t / base:6.2f} | {np.median(e):6.3f} {np.percentile(e, 95):5.3f} {e.max():5.3f}  | "
              f"{res.rms_nominal * 1e3:.2f} → {res.rms_after * 1e3:.2f}")


if __name__ == "__main__":
    main()
