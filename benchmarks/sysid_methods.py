"""Actuator identification: parameter error against rollouts and wall time, per method.

A simulated hand with hidden per-joint parameters (``hidden_dynamics(3.0, 0.1, seed=1)``:
stiffness and damping ×[1/1.5, 1.5] of the gains, friction 0.005–0.04 N·m) plays the default
probe plan (steps, ramps, chirps; fingers in parallel; 31 s); 1 mrad measurement noise.
Each method identifies stiffness ``kp``, damping ``kv`` and friction loss on the index finger
(12 parameters) and on the whole hand (48), from the nominal start. Printed per run: rollouts,
wall time, trajectory RMS, and the median and worst absolute parameter error (%); the ratio
columns compare each method's wall time and rollouts with least squares in the same process.
A figure (median parameter error vs rollouts and vs seconds) and the raw traces (JSON) go to
``--out``.

    PYTHONPATH=. python benchmarks/sysid_methods.py --out bench_out/sysid [--quick]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np


def _errors(space, x, truth):
    found = np.exp(x).reshape(len(space.joints), len(space.names))
    return 100 * np.abs(found / space.values(truth) - 1)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default="bench_out/sysid")
    ap.add_argument("--quick", action="store_true", help="small budgets (a smoke run)")
    ap.add_argument("--problems", default="index,all")
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--budgets", default=None, help="override, e.g. 'lsq:1000,cmaes:1000,bo:100'")
    ap.add_argument("--figure-from", nargs="+", default=None, help="only draw the figure from these JSON files")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.figure_from:
        traces = {}
        for f in args.figure_from:
            traces.update(json.loads(Path(f).read_text())["traces"])
        _figure(traces, out / "sysid_methods.png")
        return
    from copskin.sysid.identify import fit
    from copskin.sysid.probes import make_plan
    from copskin.sysid.simulate import hidden_dynamics, simulate_recording

    truth = hidden_dynamics(3.0, 0.1, seed=1)
    q = 0.1 if args.quick else 1.0
    budgets = {"index": [("lsq", "all", 300), ("cmaes", "all", 1000), ("bo", "all", 300)],
               "all": [("lsq", "all", 1500), ("cmaes", "all", 3000), ("bo", "all", 200)]}
    if args.budgets:
        over = {k: int(v) for k, v in (kv.split(":") for kv in args.budgets.split(","))}
        budgets = {p: [(m, mode, over.get(m, b)) for m, mode, b in lst] for p, lst in budgets.items()}
    rows, traces = [], {}
    name = "sysid_methods_" + args.problems.replace(",", "_")
    for problem in args.problems.split(","):
        plan = make_plan(joints=problem if problem != "all" else None, kp=3.0, kv=0.1)
        rec = simulate_recording(plan, truth, noise=1e-3, seed=2)
        base = None
        for method, mode, budget in budgets[problem]:
            budget = max(20, int(budget * q))
            t0 = time.perf_counter()
            res = fit(rec, method=method, mode=mode, budget=budget, seed=0, threads=args.threads)
            wall = time.perf_counter() - t0
            err = _errors(res.space, res.space.from_dynamics(res.dynamics), truth)
            tr = [(h[0], h[1], float(np.median(_errors(res.space, h[3], truth)))) for h in res.history
                  if h[3] is not None]
            traces[f"{problem}/{method}/{mode}"] = tr
            row = dict(problem=problem, params=res.space.size, method=method, mode=mode, rollouts=res.rollouts,
                       seconds=wall, rms_before_mrad=res.rms_before_mrad, rms_after_mrad=res.rms_after_mrad,
                       median_err_pct=float(np.median(err)), max_err_pct=float(err.max()),
                       max_err_kp=float(err[:, 0].max()), max_err_kv=float(err[:, 1].max()),
                       max_err_friction=float(err[:, 2].max()))
            if base is None:
                base = row
            row["time_ratio"] = wall / base["seconds"]
            row["rollout_ratio"] = res.rollouts / base["rollouts"]
            rows.append(row)
            print(f"{problem:6s} {res.space.size:3d} {method:6s} {mode:5s} rollouts {res.rollouts:5d} "
                  f"({row['rollout_ratio']:.2f}x lsq)  {wall:7.1f} s ({row['time_ratio']:.2f}x lsq)  "
                  f"RMS {res.rms_before_mrad:.2f} -> {res.rms_after_mrad:.3f} mrad  "
                  f"err median {row['median_err_pct']:.2f} %  max kp {row['max_err_kp']:.2f} "
                  f"kv {row['max_err_kv']:.2f} friction {row['max_err_friction']:.2f} %", flush=True)
            (out / f"{name}.json").write_text(json.dumps({"rows": rows, "traces": traces}, indent=1))
    _figure(traces, out / f"{name}.png")


def _figure(traces, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    problems = sorted({k.split("/")[0] for k in traces}, key=lambda p: p != "index")
    fig, axes = plt.subplots(len(problems), 2, figsize=(10, 3.4 * len(problems)), squeeze=False)
    for r, p in enumerate(problems):
        for key, tr in traces.items():
            if not key.startswith(p + "/") or not tr:
                continue
            a = np.array(tr)
            label = key.split("/", 1)[1].replace("/all", "").replace("/joint", " per joint")
            axes[r, 0].plot(a[:, 0], a[:, 2], label=label)
            axes[r, 1].plot(a[:, 1], a[:, 2], label=label)
        n = "index finger, 12 parameters" if p == "index" else "whole hand, 48 parameters"
        for c, xl in enumerate(("rollouts", "wall time (s)")):
            ax = axes[r, c]
            ax.set_yscale("log")
            ax.set_xscale("log")
            ax.set_xlabel(xl)
            ax.set_ylabel("median |parameter error| (%)")
            ax.set_title(n, fontsize=10)
            ax.grid(alpha=0.3, which="both")
        axes[r, 0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    main()
