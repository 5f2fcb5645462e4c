"""The orientation fit on a skin it was not developed on (issue 16; docs/calibration.md,
"On an independent skin").

Readings from the elastic half-space of ``tests/calibration/halfspace.py`` (full Boussinesq +
Cerruti stress integrated over each taxel's cell; per-axis gain error, crosstalk, offsets;
gravity on, tared torques, 2 mN·m torque noise, 5 mN reading noise, hidden rotations ≤ 30°),
tip (30 taxels) and phalanx (16), one and three poses. Per recording, median / p95 / max
orientation error (deg) of: the nominal rotations; the fit the tools returned before
(``fit_orientations(FitConfig())``, the joint model with its own gating); the paper's recipe
(100 Adam steps, no gain, no joint refinement, no tare correction); and what ``copskin
calibrate fit`` returns now (held-out selection: the chosen fit, or the nominal rotations when
rejected), with its verdict, the candidates' held-out torque RMS over the noise floor, and its
wall time; and the ``symmetric`` candidate fitted on all frames whatever its verdict (what the
model reaches, with its reduced χ²). ``--clean``: the same skin without shear, gain error, crosstalk and offsets.
``--family kernel``: the project's own elastic layer instead (``synthetic_recording``, exact
Jacobians, constant gravity; one pose), with the same per-taxel corruption applied to its
readings by the helper's ``corrupt`` unless ``--clean``; ``--family boussinesq``: the same with
the project's own Boussinesq–Cerruti traction (``response.py``, ``kind="boussinesq"``: the family
the ``symmetric`` candidate was developed on). ``--candidates``: the selection's candidates
(default all, :data:`copskin.calibration.validation.CANDIDATES`).

    PYTHONPATH=. python benchmarks/calibration_independent.py [--frames 2400] [--seed 0] [--clean]
        [--family halfspace|kernel|boussinesq] [--modules index_tip index_middle] [--poses 1 3]
        [--candidates configured symmetric ...]
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "calibration"))

POSES = {1: ((0.0, 0.3, 0.3, 0.3),), 3: ((0.0, 0.3, 0.3, 0.3), (0.0, 0.8, 0.6, 0.4), (0.25, 0.2, 0.2, 0.2))}


def _stats(R, truth):
    from copskin.calibration.orientation import orientation_errors_deg

    if R is None:
        return "–"
    e = orientation_errors_deg(R, truth)
    return f"{np.median(e):.2f} / {np.percentile(e, 95):.2f} / {e.max():.2f}"


def main() -> None:
    from halfspace import corrupt, halfspace_recording

    from copskin.calibration.synthetic import synthetic_recording

    from copskin.calibration.orientation import FitConfig, fit_orientations
    from copskin.calibration.problem import prepare
    from copskin.calibration.validation import candidate_configs, select_and_fit

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=2400)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--clean", action="store_true")
    ap.add_argument("--family", choices=("halfspace", "kernel", "boussinesq"), default="halfspace")
    ap.add_argument("--modules", nargs="*", default=["index_tip", "index_middle"])
    ap.add_argument("--poses", nargs="*", type=int, default=[1, 3])
    ap.add_argument("--candidates", nargs="*", default=None)
    ap.add_argument("--skip-baselines", action="store_true",
                    help="skip the 'fit before' and 'paper recipe' columns (unchanged code paths: see the docs' table)")
    args = ap.parse_args()
    torch.set_num_threads(1)
    warnings.simplefilter("ignore")
    kw = dict(shear=0.0, gain_err=0.0, crosstalk=0.0, offset=0.0) if args.clean else {}
    print("| module | poses | nominal | fit before (joint auto) | paper recipe | symmetric, full data (χ²) | fit now | "
          "verdict (held-out / floor per candidate) | s |")
    print("|---|---|---|---|---|---|---|---|---|")
    for module in args.modules:
        for P in args.poses:
            idle = args.frames // 10
            if args.family == "halfspace":
                rec, Rt, kin = halfspace_recording(module, T=args.frames - idle, idle=idle, seed=args.seed,
                                                   poses=POSES[P], **kw)
            else:
                rec, Rt, kin = synthetic_recording(module, T=args.frames - idle, idle=idle, response=args.family,
                                                   tau_noise=0.002, taxel_noise=0.005, seed=args.seed,
                                                   pose=POSES[P][0])
                if not args.clean:
                    rec = corrupt(rec, seed=args.seed)
            prob = prepare(rec, kinematics=kin)
            if args.skip_baselines:
                before = paper = None
            else:
                before = fit_orientations(prob, FitConfig())
                paper = fit_orientations(prob, FitConfig(joint=0, learn_gain=False, tare_correction=False))
            symcfg = candidate_configs(FitConfig(), ["symmetric"])["symmetric"]
            sym = fit_orientations(prob, symcfg)
            t0 = time.perf_counter()
            sel = select_and_fit(prob, FitConfig(), **({"names": tuple(args.candidates)} if args.candidates else {}))
            wall = time.perf_counter() - t0
            now = sel.result.rotations if sel.accepted else prob.array.rotations_np
            verdict = (f"{sel.chosen}" if sel.accepted else "rejected") + " (" + ", ".join(
                f"{n} –" if s.skipped else f"{n} {s.ratio:.1f}x" for n, s in sel.scores.items()) + ")"
            print(f"| {module} | {P} | {_stats(prob.array.rotations_np, Rt)} | {_stats(before and before.rotations, Rt)} | "
                  f"{_stats(paper and paper.rotations, Rt)} | {_stats(sym.rotations, Rt)} ({sym.joint.get('chi2', float('nan')):.2f}) | "
                  f"{_stats(now, Rt)} | {verdict} | {wall:.1f} |", flush=True)


if __name__ == "__main__":
    main()
