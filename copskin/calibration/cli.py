"""``copskin calibrate collect | fit | delay`` (registered in :data:`copskin.cli.VERBS`)."""

from __future__ import annotations

import argparse
from pathlib import Path

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="action", metavar="ACTION", required=True)
    c = sub.add_parser("collect", help="collect a calibration recording in simulation")
    c.add_argument("--module", default="index_tip", help="module to calibrate (default index_tip)")
    c.add_argument("--finger", default=None, help="the module's finger (checked against --module)")
    c.add_argument("--samples", type=int, default=2400)
    c.add_argument("--out", default="data.h5")
    c.add_argument("--max-offset-deg", type=float, default=30.0, help="hidden rotation offsets up to this angle")
    c.add_argument("--tau-noise", type=float, default=0.002, help="joint torque noise (N·m, std)")
    c.add_argument("--taxel-noise", type=float, default=0.005, help="taxel force noise (N, std per axis)")
    c.add_argument("--response", default="kernel", choices=("cop", "kernel", "boussinesq"),
                   help="readings from MuJoCo's contact: 'cop' (the CoP mapping cop_to_taxels, the paper's "
                        "simulation) or an elastic-layer kernel (independent response; default kernel)")
    c.add_argument("--seed", type=int, default=0)
    c.add_argument("--nthread", type=int, default=2)
    f = sub.add_parser("fit", help="fit taxel orientations from a recording")
    f.add_argument("data", help="calibration recording (HDF5, docs/calibration.md)")
    f.add_argument("--out", default="rotations.yaml")
    f.add_argument("--truth", default=None, help="true rotations YAML (from collect) to report errors against")
    f.add_argument("--steps", type=int, default=100)
    f.add_argument("--lr", type=float, default=0.1)
    f.add_argument("--rounds", type=int, default=1, help="Adam rounds, points re-estimated between them")
    f.add_argument("--joint", type=int, default=20,
                   help="Levenberg–Marquardt iterations of the errors-in-variables refinement (0: Adam only)")
    f.add_argument("--gains", default="global", choices=("none", "global", "taxel"),
                   help="readings' gains fitted by the joint refinement")
    f.add_argument("--tau-noise", type=float, default=None, help="torque noise (N·m; default: from idle frames)")
    f.add_argument("--taxel-noise", type=float, default=None, help="reading noise (N; default: from idle frames)")
    f.add_argument("--init", default="nominal", choices=("nominal", "lstsq"))
    f.add_argument("--point", default="gaussian", choices=("gaussian", "paper"))
    f.add_argument("--learn-mapping", action="store_true", help="also fit σ and λ")
    f.add_argument("--no-gain", action="store_true", help="keep the force gain at 1")
    f.add_argument("--seed", type=int, default=0)
    f.add_argument("--plots", default=None, help="folder for the figures (default: next to --out)")
    d = sub.add_parser("delay", help="sensor delay: tactile onset vs joint-torque onset in a recording")
    d.add_argument("data", help="calibration recording (HDF5)")
    d.add_argument("--max-lag", type=float, default=0.5, help="largest delay searched (s)")


def _collect(args) -> int:
    from rich.console import Console
    from rich.progress import Progress

    from .calibfile import save_calibration
    from .collect import CollectConfig, collect
    from .dataset import finger_of_module, save_recording
    from .response import ElasticLayer

    console = Console()
    if args.finger is not None and args.finger != finger_of_module(args.module):
        raise SystemExit(f"--finger {args.finger}: module {args.module} sits on the {finger_of_module(args.module)} finger")
    cfg = CollectConfig(module=args.module, samples=args.samples, max_offset_deg=args.max_offset_deg,
                        tau_noise=args.tau_noise, taxel_noise=args.taxel_noise, seed=args.seed,
                        nthread=args.nthread, response="cop" if args.response == "cop" else "elastic",
                        layer=ElasticLayer(kind="kernel" if args.response == "cop" else args.response))
    with Progress(console=console, transient=True) as prog:
        task = prog.add_task("simulated presses", total=cfg.samples)
        res = collect(cfg, progress=lambda done, total: prog.update(task, completed=done, total=total))
    out = Path(args.out)
    save_recording(res.recording, out)
    truth = out.with_suffix(".truth.yaml")
    save_calibration(truth, cfg.module, res.true_rotations, extra={"kind": "hidden true rotations (simulation)",
                                                                     "collect": cfg.to_dict()})
    console.print(f"wrote {out} ({res.recording.num_frames} frames, {res.rejected} presses rejected and "
                  f"replaced) and the hidden truth {truth}")
    return 0


def _fit(args) -> int:
    import numpy as np
    import torch
    from rich.console import Console
    from rich.table import Table

    from .calibfile import load_calibration, save_calibration
    from .dataset import load_recording
    from .orientation import FitConfig, fit_orientations, orientation_errors_deg
    from .plots import plot_loss, plot_taxel_errors
    from .problem import prepare

    console = Console()
    rec = load_recording(args.data)
    cfg = FitConfig(steps=args.steps, lr=args.lr, rounds=args.rounds, init=args.init,
                    learn_mapping=args.learn_mapping, learn_gain=not args.no_gain, seed=args.seed, joint=args.joint,
                    gains=args.gains, tau_noise=args.tau_noise, taxel_noise=args.taxel_noise)
    torch.set_num_threads(1)
    prob = prepare(rec, point=args.point)
    res = fit_orientations(prob, cfg)
    truth = load_calibration(args.truth)["rotations"] if args.truth else None
    extra = {"mapping": {"sigma": res.sigma, "lam": res.lam, "gain": res.gain, "point": args.point},
             "residual_Nm": {"rms_nominal": res.rms_nominal, "rms_init": res.rms_init, "rms_after": res.rms_after,
                             "drop": res.residual_drop, "excess_drop": _finite_or_none(res.excess_drop)},
             "joint": {k: v for k, v in res.joint.items() if k != "cost"},
             "taxel_gains": None if res.taxel_gains is None else [float(x) for x in res.taxel_gains],
             "recording": {"path": str(args.data), **res.counts}, "fit": cfg.to_dict(), "seconds": res.seconds}
    table = Table(title=f"{rec.module}: orientation fit on {prob.num_samples} contact frames")
    table.add_column("quantity")
    table.add_column("value", justify="right")
    table.add_row("torque RMS, nominal rotations (mN·m)", f"{res.rms_nominal * 1e3:.3f}")
    table.add_row("torque RMS, after the fit (mN·m)", f"{res.rms_after * 1e3:.3f}")
    table.add_row("residual drop", f"{res.residual_drop:.1f}×")
    if res.excess_drop is not None:
        table.add_row("drop of the residual above the idle torque noise", f"{res.excess_drop:.1f}×")
    if res.joint.get("chi2") is not None:
        table.add_row("joint refinement: reduced χ² / iterations", f"{res.joint['chi2']:.3f} / {res.joint['iterations']}")
    table.add_row("force gain / σ (pitch)", f"{res.gain:.3f} / {res.sigma / prob.array.pitch:.3f}")
    table.add_row("median predicted std (deg)", f"{np.median(res.angle_std_deg):.2f}")
    table.add_row("flagged taxels", str(res.flagged) if res.flagged else "none")
    if truth is not None:
        e0 = orientation_errors_deg(res.nominal_rotations, truth)
        e1 = orientation_errors_deg(res.rotations, truth)
        extra["errors_deg"] = {"nominal": {"median": float(np.median(e0)), "p95": float(np.percentile(e0, 95)),
                                           "max": float(e0.max())},
                               "fitted": {"median": float(np.median(e1)), "p95": float(np.percentile(e1, 95)),
                                          "max": float(e1.max()), "per_taxel": e1.tolist()}}
        table.add_row("error vs truth, nominal: median / p95 / max (deg)",
                      f"{np.median(e0):.2f} / {np.percentile(e0, 95):.2f} / {e0.max():.2f}")
        table.add_row("error vs truth, fitted: median / p95 / max (deg)",
                      f"{np.median(e1):.2f} / {np.percentile(e1, 95):.2f} / {e1.max():.2f}")
    table.add_row("fit time (s)", f"{res.seconds:.2f}")
    console.print(table)
    extra["warnings"] = res.warnings()
    for w in extra["warnings"]:
        console.print(f"[yellow]warning: {w}[/yellow]")
    out = Path(args.out)
    save_calibration(out, rec.module, res.rotations, angle_std_deg=res.angle_std_deg,
                     active_samples=res.active_samples, flagged=res.flagged, extra=extra)
    plots = Path(args.plots) if args.plots else out.parent
    stem = out.stem
    p1 = plot_loss(res, plots / f"{stem}_loss.png")
    p2 = plot_taxel_errors(res, plots / f"{stem}_taxels.png", truth)
    console.print(f"wrote {out}, {p1}, {p2}")
    return 0


def _finite_or_none(x):
    import math

    return None if x is None or not math.isfinite(x) else float(x)


def _delay(args) -> int:
    import numpy as np

    from .dataset import load_recording
    from .delay import estimate_delay, resample_uniform

    rec = load_recording(args.data)
    ref = np.linalg.norm(rec.tau - np.median(rec.tau, axis=0), axis=1)
    sig = np.linalg.norm(rec.taxel_forces, axis=-1).max(axis=1)
    t, a = resample_uniform(rec.time, ref)
    _, b = resample_uniform(rec.time, sig)
    est = estimate_delay(a, b, float(t[1] - t[0]), max_lag=args.max_lag)
    print(f"tactile delay behind joint torques: {est.delay * 1e3:.1f} ms (correlation peak {est.peak:.2f}, "
          f"grid step {est.dt * 1e3:.1f} ms)")
    return 0


def run(args: argparse.Namespace) -> int:
    try:
        return {"collect": _collect, "fit": _fit, "delay": _delay}[args.action](args)
    except ValueError as exc:  # bad input: say what is wrong, no traceback
        import sys

        print(f"copskin calibrate {args.action}: error: {exc}", file=sys.stderr)
        return 2
