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

    PYTHONPATH=. python benchmarks/sysid_methods.py --out bench_out/sysid [--quick] [--plan v1 --samples probed]

(The table in docs/benchmarks.md was measured before issue 16 changed the defaults: ``--plan v1
--samples probed`` gives its plan and objective.)

``--accuracy`` measures least squares alone over hidden-parameter draws and noise draws (issue
16: ≤ 2 % on every parameter at 1 mrad): per draw ``hidden_dynamics(3.0, 0.1, seed=D)`` for D in
``--draws``, the plan (``--plan default``: today's ``sysid probe`` defaults; ``--plan v1``: the
plan before issue 16, step 0.2 rad, ramp, chirp 0.1 rad) on ``--joints``, simulated with 1 mrad
noise for each seed in ``--noise-seeds`` (and ``--command-delay`` s hidden), fitted with the
defaults of ``copskin sysid fit`` (``--samples``, ``--fit-delay MAX_S`` as in the CLI: every sim
timestep from 0 to MAX_S). Printed per fit: rollouts, residual / noise, the delay found, the
worst |error| of each parameter; per draw the worst parameter error's median and max over the
noise seeds; and the Cramér-Rao bound of every parameter at the truth
(``identify.parameter_std``, 1 mrad), the same for every noise seed. ``--crb`` prints only the
bound (no fits; seconds per plan):

    PYTHONPATH=. python benchmarks/sysid_methods.py --accuracy --draws 1,2,3 --noise-seeds 2,3,4 --out experiments/results/sysid_accuracy
    PYTHONPATH=. python benchmarks/sysid_methods.py --accuracy --command-delay 0.01 --fit-delay 0.015 ...
    PYTHONPATH=. python benchmarks/sysid_methods.py --crb --plan v1 --draws 1,2,3,4,5,6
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
    ap.add_argument("--accuracy", action="store_true", help="lsq over hidden and noise draws (see the docstring)")
    ap.add_argument("--crb", action="store_true", help="only the Cramer-Rao bound per draw (no fits)")
    ap.add_argument("--draws", default="1,2,3", help="hidden-parameter seeds (--accuracy, --crb)")
    ap.add_argument("--noise-seeds", default="2,3,4", help="measurement-noise seeds (--accuracy)")
    ap.add_argument("--plan", choices=tuple(PLANS), default="default", help="probe plan (--accuracy, --crb)")
    ap.add_argument("--joints", default="index", help="probed and fitted joints (--accuracy, --crb)")
    ap.add_argument("--samples", choices=("all", "probed"), default="all", help="objective samples (--accuracy)")
    ap.add_argument("--command-delay", type=float, default=0.0, help="hidden command delay, s (--accuracy)")
    ap.add_argument("--fit-delay", type=float, default=None, help="scan the delay from 0 to this, s (--accuracy)")
    ap.add_argument("--parameters", default="kp,kv,frictionloss",
                    help="fitted parameters (--accuracy; the bound of --crb is for kp,kv,frictionloss)")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.accuracy or args.crb:
        _accuracy(args, out)
        return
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
        plan = make_plan(joints=problem if problem != "all" else None, kp=3.0, kv=0.1, **PLANS[args.plan])
        rec = simulate_recording(plan, truth, noise=1e-3, seed=2)
        base = None
        for method, mode, budget in budgets[problem]:
            budget = max(20, int(budget * q))
            t0 = time.perf_counter()
            res = fit(rec, method=method, mode=mode, budget=budget, seed=0, threads=args.threads, samples=args.samples)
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


#: probe plans of --accuracy / --crb: ProbeConfig overrides
PLANS = {"default": {}, "v1": dict(kinds=("step", "ramp", "chirp"), step_amplitude=0.2, chirp_amplitude=0.1)}


def _accuracy(args, out: Path) -> None:
    from copskin.sysid.identify import fit, fit_with_delay, parameter_std
    from copskin.sysid.probes import make_plan
    from copskin.sysid.simulate import hidden_dynamics, simulate_recording

    plan = make_plan(joints=args.joints, kp=3.0, kv=0.1, **PLANS[args.plan])
    draws = [int(d) for d in args.draws.split(",")]
    seeds = [int(d) for d in args.noise_seeds.split(",")]
    tag = (f"sysid_accuracy_{args.joints}_{args.plan}_{args.samples}"
           + ("" if args.parameters == "kp,kv,frictionloss" else "_" + args.parameters.replace(",", "_"))
           + (f"_delay{1e3 * args.command_delay:g}ms"
           if args.command_delay else "") + (f"_fit{1e3 * args.fit_delay:g}ms" if args.fit_delay else "")
           + ("_crb" if args.crb else ""))
    print(f"plan {args.plan} ({plan.duration:.1f} s, {len(plan.segments)} probes), joints {args.joints}, samples "
          f"{args.samples}, hidden delay {1e3 * args.command_delay:g} ms, fit delay "
          f"{'none' if args.fit_delay is None else f'0..{1e3 * args.fit_delay:g} ms'}", flush=True)
    rows, summary = [], []
    for d in draws:
        truth = hidden_dynamics(3.0, 0.1, seed=d)
        clean = simulate_recording(plan, truth, noise=0.0, command_delay=args.command_delay)
        cov = parameter_std(clean, truth, noise=1e-3, samples=args.samples, command_delay=args.command_delay,
                            threads=args.threads, covariance=True)
        sd = np.sqrt(np.diag(cov))
        crb = 100 * sd.reshape(-1, 3)
        corr = (cov / np.outer(sd, sd))[0::3, 1::3].diagonal()  # kp-kv of each joint
        print(f"draw {d}: Cramer-Rao bound at 1 mrad (%, per joint) kp {np.round(crb[:, 0], 2)} kv "
              f"{np.round(crb[:, 1], 2)} friction {np.round(crb[:, 2], 2)}; largest {crb.max():.2f} %; "
              f"kp-kv correlation {np.round(corr, 3)}", flush=True)
        worst = []
        for s in ([] if args.crb else seeds):
            rec = simulate_recording(plan, truth, noise=1e-3, seed=s, command_delay=args.command_delay)
            t0 = time.perf_counter()
            kw = dict(method="lsq", samples=args.samples, threads=args.threads, parameters=args.parameters.split(","))
            if args.fit_delay is not None:
                grid = [k * 0.005 for k in range(int(args.fit_delay / 0.005 + 1e-9) + 1)]
                res = fit_with_delay(rec, delays=grid, **kw)
            else:
                res = fit(rec, **kw)
            wall = time.perf_counter() - t0
            err = _errors(res.space, res.space.from_dynamics(res.dynamics), truth)
            row = dict(draw=d, noise_seed=s, rollouts=res.rollouts, seconds=wall, rms_mrad=res.rms_after_mrad,
                       noise_mrad=res.noise_mrad, ratio=res.rms_after_mrad / res.noise_mrad,
                       delay_ms=1e3 * res.config.command_delay, rejected=bool(res.rejections()),
                       delay_scan=res.delay_scan, err_pct=err.tolist(), crb_pct=crb.tolist(),
                       worst_pct=float(err.max()), worst_param=res.space.labels()[int(np.argmax(err))])
            rows.append(row)
            worst.append(row["worst_pct"])
            print(f"  draw {d} noise {s}: {res.rollouts} rollouts, {wall:.0f} s, residual {row['ratio']:.3f}x noise, "
                  f"delay {row['delay_ms']:.0f} ms{' REJECTED' if row['rejected'] else ''}; worst |err| "
                  + " ".join(f"{n} {err[:, k].max():.2f}" for k, n in enumerate(res.space.names))
                  + f" % (worst {row['worst_param']} {row['worst_pct']:.2f} %)", flush=True)
            (out / f"{tag}.json").write_text(json.dumps({"args": vars(args), "rows": rows, "summary": summary}, indent=1))
        summary.append(dict(draw=d, crb_max_pct=float(crb.max()), crb_pct=crb.tolist(), kp_kv_corr=corr.tolist(),
                            worst_median_pct=float(np.median(worst)) if worst else None,
                            worst_max_pct=float(np.max(worst)) if worst else None))
        if worst:
            print(f"draw {d}: worst parameter error over {len(worst)} noise seeds: median {np.median(worst):.2f} %, "
                  f"max {np.max(worst):.2f} %", flush=True)
        (out / f"{tag}.json").write_text(json.dumps({"args": vars(args), "rows": rows, "summary": summary}, indent=1))
    if rows:
        w = [r["worst_pct"] for r in rows]
        print(f"all {len(w)} fits: worst parameter error median {np.median(w):.2f} %, max {np.max(w):.2f} %; "
              f"<= 2 % in {sum(x <= 2 for x in w)}/{len(w)}", flush=True)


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
