"""The tare correction's effect (docs/calibration.md, "The tare's own error"), both ways.

* ``redraw``: the seed-0 index-tip recording of the issue's check (2400 MuJoCo presses), fitted
  as recorded and with four fresh draws of its 2 mN·m torque noise on the same clean torques,
  with and without the correction (and the offset it estimates against the idle mean's error);
* ``synthetic``: exact-Jacobian recordings (kernel readings), 6 seeds, tip and phalanx;
* ``short``: 400 MuJoCo presses on the phalanx, seeds 2–5;
* ``residual``: the direction check against the torques before the noise, at the nominal, the
  fitted and the true rotations (one-pose recordings of tip and phalanx, seed 0), and the
  phalanx fit with the true contact points and noise-free torques.

    PYTHONPATH=. python benchmarks/calibration_tare.py [--parts redraw synthetic short residual]
"""

from __future__ import annotations

import argparse
import dataclasses
import warnings

import numpy as np
import torch


def _fit(rec, tare=True, kinematics=None, points=None, **cfg):
    from copskin.calibration.orientation import FitConfig, fit_orientations
    from copskin.calibration.problem import prepare

    prob = prepare(rec, kinematics=kinematics)
    if points is not None:
        prob = prob.with_points(torch.from_numpy(points[prob.rows]))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return prob, fit_orientations(prob, FitConfig(tare_correction=tare, **cfg))


def _med(res, truth):
    from copskin.calibration.orientation import orientation_errors_deg

    return float(np.median(orientation_errors_deg(res.rotations, truth)))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--parts", nargs="+", default=["redraw", "synthetic", "short", "residual"])
    args = ap.parse_args()
    torch.set_num_threads(1)
    from copskin.calibration.collect import CollectConfig, collect
    from copskin.calibration.synthetic import synthetic_recording

    cols = {}

    def col(module, samples=2400, seed=0):
        key = (module, samples, seed)
        if key not in cols:
            cols[key] = collect(CollectConfig(module=module, samples=samples, seed=seed))
        return cols[key]

    if "redraw" in args.parts:
        c = col("index_tip")
        idle = np.linalg.norm(c.force_s, axis=1) == 0
        print("redraw (index_tip, 2400 presses, seed 0): median error without → with the correction (deg)")
        for k in [-1, 0, 1, 2, 3]:
            rec = c.recording
            if k >= 0:
                noise = 0.002 * np.random.default_rng(100 + k).standard_normal(rec.tau.shape)
                rec = dataclasses.replace(rec, tau=c.tau_clean + noise)
            _, off = _fit(rec, tare=False)
            _, on = _fit(rec)
            drawn = -(rec.tau - c.tau_clean)[idle].mean(0)  # what the tared torques carry
            print(f"  {'as recorded' if k < 0 else f'redraw {k}':12s} {_med(off, c.true_rotations):.3f} → "
                  f"{_med(on, c.true_rotations):.3f}; offset (mN·m) {np.round(np.array(on.joint['tare_offset_Nm'][0]) * 1e3, 2)}"
                  f" against the idle mean's {np.round(drawn * 1e3, 2)}", flush=True)
    if "synthetic" in args.parts:
        print("synthetic (kernel readings, exact Jacobians), 6 seeds: mean median error without / with (deg)")
        for module, T, idle in (("index_tip", 2160, 240), ("index_middle", 2160, 240), ("index_middle", 360, 40)):
            e = {False: [], True: []}
            for seed in range(6):
                rec, Rt, kin = synthetic_recording(module, T=T, idle=idle, response="kernel", tau_noise=0.002,
                                                   taxel_noise=0.005, seed=10 + seed)
                for tare in e:
                    e[tare].append(_med(_fit(rec, tare, kin)[1], Rt))
            print(f"  {module} {T} contacts: {np.mean(e[False]):.3f} / {np.mean(e[True]):.3f} "
                  f"(per seed {np.round(e[False], 3)} / {np.round(e[True], 3)})", flush=True)
    if "short" in args.parts:
        print("short (index_middle, 400 MuJoCo presses): median error without → with (deg)")
        for seed in (2, 3, 4, 5):
            c = col("index_middle", 400, seed)
            print(f"  seed {seed}: {_med(_fit(c.recording, False)[1], c.true_rotations):.3f} → "
                  f"{_med(_fit(c.recording)[1], c.true_rotations):.3f}", flush=True)
    if "residual" in args.parts:
        from copskin.calibration.joint_stage import direction_predict
        from copskin.calibration.problem import prepare

        print("residual: direction check against the clean torques (mN·m), nominal / fitted / true rotations")
        for module in ("index_tip", "index_middle"):
            c = col(module)
            prob, res = _fit(c.recording)
            clean = prepare(dataclasses.replace(c.recording, tau=c.tau_clean)).tau
            rms = []
            for R in (res.nominal_rotations, res.rotations, c.true_rotations):
                p = dataclasses.replace(prob, tau=clean)
                rms.append(float(np.sqrt(((direction_predict(p, torch.from_numpy(R)) - clean.numpy()) ** 2).mean())))
            print(f"  {module}: {rms[0] * 1e3:.2f} / {rms[1] * 1e3:.2f} / {rms[2] * 1e3:.2f} "
                  f"(drop {rms[0] / rms[1]:.1f}x)", flush=True)
        c = col("index_middle")
        rec = dataclasses.replace(c.recording, tau=c.tau_clean)
        print(f"  index_middle, noise-free torques: {_med(_fit(rec, tau_noise=0.002)[1], c.true_rotations):.3f}°, "
              f"and with the true contact points "
              f"{_med(_fit(rec, points=c.point_s, tau_noise=0.002)[1], c.true_rotations):.3f}°")


if __name__ == "__main__":
    main()
