"""``copskin calibrate collect | fit | apply | gains | export | align | delay`` (registered in
:data:`copskin.cli.VERBS`; ``apply``: :mod:`copskin.cli._calibrate_apply`, ``gains``:
:mod:`copskin.cli._calibrate_gains`)."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from copskin.errors import (UsageError, input_file, nonnegative_float, nonnegative_int, output_dir, output_file,
                            positive_float, positive_int, user_input)

from copskin.calibration.dataset import finger_of_module, load_recording, save_recording
from copskin.calibration.delay import estimate_delay, resample_uniform
from copskin.calibration.export import export_whole_hand
from copskin.calibration.plots import plot_loss, plot_taxel_errors
from copskin.cli._calibrate_apply import add_apply_arguments, apply
from copskin.cli._calibrate_gains import add_gains_arguments, gains

__all__ = ["add_arguments", "run", "REJECTED_EXIT"]

#: exit code of ``copskin calibrate fit`` when no candidate explains held-out torques (docs/calibration.md)
REJECTED_EXIT = 3
CANDIDATES = ("configured", "symmetric", "symmetric-gain", "taxel-gain", "paper", "refined", "sum")  # copskin.calibration.validation.CANDIDATES (no torque import here)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="action", metavar="ACTION", required=True)
    c = sub.add_parser("collect", help="collect a calibration recording in simulation")
    c.add_argument("--module", default="index_tip", help="module to calibrate (default index_tip)")
    c.add_argument("--finger", default=None, help="the module's finger (checked against --module)")
    c.add_argument("--samples", type=positive_int, default=2400)
    c.add_argument("--out", default="data.h5")
    c.add_argument("--max-offset-deg", type=nonnegative_float, default=30.0, help="hidden rotation offsets up to this angle")
    c.add_argument("--tau-noise", type=nonnegative_float, default=0.002, help="joint torque noise (N·m, std)")
    c.add_argument("--taxel-noise", type=nonnegative_float, default=0.005, help="taxel force noise (N, std per axis)")
    c.add_argument("--response", default="kernel", choices=("cop", "kernel", "boussinesq"),
                   help="readings from MuJoCo's contact: 'cop' (the CoP mapping cop_to_taxels, the paper's "
                        "simulation) or an elastic-layer kernel (independent response; default kernel)")
    c.add_argument("--pose", action="append", default=None, metavar="Q0,Q1,Q2,Q3",
                   help="calibration pose of the finger's four joints (rad); repeat for several poses, the "
                        "samples split evenly (default: one pose, the finger's: 0,0.3,0.3,0.3; the thumb's "
                        "0.6,0.3,0.3,0.3, inside its joint 0 range [0.263, 1.396])")
    c.add_argument("--multi-pose", action="store_true",
                   help="use the three built-in calibration poses of the finger (collect.MULTI_POSES; the thumb's "
                        "collect.THUMB_MULTI_POSES)")
    c.add_argument("--seed", type=int, default=0)
    c.add_argument("--nthread", type=positive_int, default=2)
    c.add_argument("--world", choices=("emulator",), default=None,
                   help="read the presses through the emulated world's skin and client instead of collect's "
                        "reading model (docs/world.md): real.yaml's elastic response, rotations, gains, offsets, "
                        "noise, drift; the truth file holds the world's true rotations of the module")
    c.add_argument("--world-config", default=None, help="with --world: the world file (default real.yaml)")
    c.add_argument("--world-calibration", default="nominal",
                   help="with --world: the client's calibration: nominal (default: nominal gains, the tare sets "
                        "the offsets), truth (the world's true gains and drift), or a calibration YAML "
                        "(copskin hw check --out)")
    c.add_argument("--hold", choices=("world", "stiff"), default="world",
                   help="with --world: the finger's servos: the world's at --kp/--kv (its factors and friction "
                        "loss) or collect's frictionless stiff hold (default world)")
    c.add_argument("--kp", type=positive_float, default=200.0, help="the hold's P gain (default 200)")
    c.add_argument("--kv", type=nonnegative_float, default=2.0, help="the hold's D gain (default 2)")
    f = sub.add_parser("fit", help="fit taxel orientations from a recording")
    f.add_argument("data", help="calibration recording (HDF5, docs/calibration.md)")
    f.add_argument("--out", default="rotations.yaml")
    f.add_argument("--truth", default=None, help="true rotations YAML (from collect) to report errors against")
    f.add_argument("--steps", type=nonnegative_int, default=100)
    f.add_argument("--lr", type=positive_float, default=0.1)
    f.add_argument("--rounds", type=positive_int, default=1, help="Adam rounds, points re-estimated between them")
    f.add_argument("--joint", type=nonnegative_int, default=30,
                   help="Levenberg–Marquardt iterations of the errors-in-variables refinement (0: Adam only)")
    f.add_argument("--joint-model", default="auto", choices=("auto", "cop", "parallel"),
                   help="readings' model of the joint refinement: the CoP mapping, parallel copies of the load, "
                        "or auto (the first whose chi-square fits)")
    f.add_argument("--gains", default="global", choices=("none", "global", "taxel"),
                   help="readings' gains fitted by the joint refinement")
    f.add_argument("--contact-threshold", type=positive_float, default=0.05,
                   help="a frame is a contact when its largest taxel norm exceeds this (N), idle below it; "
                        "set it well above the reading noise")
    f.add_argument("--tau-noise", type=positive_float, default=None, help="torque noise (N·m; default: from idle frames)")
    f.add_argument("--taxel-noise", type=positive_float, default=None, help="reading noise (N; default: from idle frames)")
    f.add_argument("--init", default="nominal", choices=("nominal", "lstsq"))
    f.add_argument("--point", default="gaussian", choices=("gaussian", "paper"))
    f.add_argument("--learn-mapping", action="store_true", help="also fit σ and λ")
    f.add_argument("--no-tare-correction", action="store_true",
                   help="trust the tare (idle-frame mean) exactly instead of estimating its common error")
    f.add_argument("--no-gain", action="store_true", help="keep the force gain at 1")
    f.add_argument("--seed", type=int, default=0)
    f.add_argument("--mapping", default="auto", choices=("auto",) + CANDIDATES,
                   help="torque mapping, chosen by held-out torque residual: auto (every candidate), configured "
                        "(the fit the other flags describe), symmetric (a learned symmetry-constrained response: any "
                        "isotropic layer), symmetric-gain (the same with a learned gain per taxel), taxel-gain (the "
                        "configured fit with a learned gain per taxel; skipped when configured ended in the parallel "
                        "model, which has no gains), "
                        "paper (the paper's plain recipe), refined (refined CoP points, global gain), sum (force sum, "
                        "global gain); auto tries them in this order and stops at the first accepted")
    f.add_argument("--folds", type=positive_int, default=4, help="cross-validation folds over the contact frames (>= 2)")
    f.add_argument("--accept-ratio", type=positive_float, default=None,
                   help="accept a fit whose held-out torque RMS is at most this times the idle frames' noise floor "
                        "(and below the nominal rotations'); default: consistent with noise at 3 sigma of the two "
                        "estimates' sampling error (about 1.08 at 2400 frames). Otherwise the calibration is "
                        "rejected: the nominal rotations are written with status 'rejected' and the exit code is 3")
    f.add_argument("--dead", default=None, metavar="I,J,...",
                   help="taxels (0-based module indices) known dead, e.g. 4,14: left out of the fit and written with "
                        "their nominal rotations, flagged. A channel that reads one value in every frame and is not "
                        "declared dead is an error")
    f.add_argument("--skin", default=None, metavar="SKIN.yaml",
                   help="the client's calibration file (copskin hw check --out): its dead taxels (masked) of the "
                        "recording's module are declared dead, as with --dead (both: the union)")
    f.add_argument("--plots", default=None, help="folder for the figures (default: next to --out)")
    add_apply_arguments(sub)
    add_gains_arguments(sub)
    e = sub.add_parser("export", help="one module's calibration recording from a whole-hand hardware recording")
    e.add_argument("recording", help="whole-hand recording (copskin.recording/1, docs/recording.md)")
    e.add_argument("--finger", required=True, help="the module's finger (index, middle, ring, thumb)")
    e.add_argument("--module", required=True, help="module to calibrate, e.g. index_tip")
    e.add_argument("--out", default="data.h5")
    e.add_argument("--rotations", default=None,
                   help="the rotations the recording's sensor-frame taxels were made with: a "
                        "copskin.xela_calibration/1 or copskin.taxel_rotations/1 YAML (default: nominal)")
    a = sub.add_parser("align", help="fit the mapping's σ, λ to paired data (readings and CoP of the same contacts)")
    a.add_argument("paired", help="copskin.recording/1 file: 'taxels' (T, 368, 3) sensor-frame readings and, "
                                  "unless --cop is given, the reference 'cop_force'/'cop_point' (T, 18, 3)")
    a.add_argument("--cop", default=None, help="row-aligned copskin.recording/1 file with the reference CoP "
                                               "(e.g. the simulator's replay of the same rollout)")
    a.add_argument("--modules", nargs="*", default=None, help="modules to align (default: every module in contact)")
    a.add_argument("--normal-only", action="store_true", help="compare the surface-normal force only")
    a.add_argument("--steps", type=positive_int, default=200)
    a.add_argument("--min-contacts", type=positive_int, default=20)
    a.add_argument("--out", default="alignment.yaml")
    d = sub.add_parser("delay", help="sensor delay: tactile onset vs joint-torque onset in a recording")
    d.add_argument("data", help="calibration recording (HDF5)")
    d.add_argument("--max-lag", type=positive_float, default=0.5, help="largest delay searched (s)")


def _pose_arg(text: str) -> tuple:
    try:
        q = tuple(float(v) for v in text.split(","))
    except ValueError:
        q = ()
    if len(q) != 4 or not all(math.isfinite(v) for v in q):
        raise UsageError(f"--pose {text!r}: expected four comma-separated joint angles in rad, e.g. 0,0.3,0.3,0.3")
    return q


def _finger(module: str, flag: str = "--module") -> str:
    with user_input(flag, fields={"module": flag}):
        return finger_of_module(module)


def _recording(path, flag: str):
    """The calibration recording the user named by ``flag`` (its problems are theirs)."""
    input_file(path, flag)
    with user_input(flag):
        return load_recording(path)


#: CollectConfig / FitConfig fields their validators name -> this command's flags
_COLLECT_FLAGS = {"CollectConfig samples": "--samples", "CollectConfig max_offset_deg": "--max-offset-deg",
                  "CollectConfig tau_noise, taxel_noise": "--tau-noise/--taxel-noise",
                  "CollectConfig poses": "--pose", "CollectConfig module": "--module"}
_FIT_FLAGS = {"FitConfig steps": "--steps", "FitConfig lr": "--lr", "FitConfig rounds": "--rounds",
              "FitConfig init": "--init", "FitConfig joint_model": "--joint-model"}


def _collect(args) -> int:
    from rich.console import Console
    from rich.progress import Progress

    from copskin.calibration.calibfile import save_calibration
    from copskin.calibration.collect import CollectConfig, collect, multi_poses
    from copskin.calibration.response import ElasticLayer

    finger = _finger(args.module)
    if args.finger is not None and args.finger != finger:
        raise UsageError(f"--finger {args.finger}: module {args.module} sits on the {finger} finger")
    if args.pose and args.multi_pose:
        raise UsageError("--pose and --multi-pose: give one or the other")
    poses = multi_poses(args.module) if args.multi_pose else (tuple(_pose_arg(p) for p in args.pose) if args.pose else None)
    out = output_file(args.out, "--out")
    output_file(out.with_suffix(".truth.yaml"), "--out (its .truth.yaml)")
    with user_input("--pose" if args.pose else "collect settings", fields=_COLLECT_FLAGS):
        cfg = CollectConfig(module=args.module, samples=args.samples, max_offset_deg=args.max_offset_deg,
                            poses=poses, tau_noise=args.tau_noise, taxel_noise=args.taxel_noise, seed=args.seed,
                            nthread=args.nthread, response="cop" if args.response == "cop" else "elastic",
                            kp=args.kp, kv=args.kv,
                            layer=ElasticLayer(kind="kernel" if args.response == "cop" else args.response))
        cfg.validate()
    console = Console()
    if args.world:
        return _collect_world(args, cfg, out, console)
    with Progress(console=console, transient=True) as prog:
        task = prog.add_task("simulated presses", total=cfg.samples)
        res = collect(cfg, progress=lambda done, total: prog.update(task, completed=done, total=total))
    save_recording(res.recording, out)
    truth = out.with_suffix(".truth.yaml")
    save_calibration(truth, cfg.module, res.true_rotations, extra={"kind": "hidden true rotations (simulation)",
                                                                     "collect": cfg.to_dict()})
    console.print(f"wrote {out} ({res.recording.num_frames} frames, {res.rejected} presses rejected and "
                  f"replaced) and the hidden truth {truth}")
    return 0


def _collect_world(args, cfg, out, console) -> int:
    """``collect --world emulator`` (:func:`copskin.hardware.world_calibration.collect_through_world`)."""
    from rich.progress import Progress

    from copskin.calibration.calibfile import save_calibration
    from copskin.hardware.calibration import XelaCalibration
    from copskin.hardware.world import WorldSkin
    from copskin.hardware.world_calibration import collect_through_world
    from copskin.hardware.world_config import WorldConfig, default_world_path

    path = args.world_config or default_world_path()
    input_file(path, "--world-config")
    with user_input(f"--world-config {path}"):
        world = WorldConfig.load(path)
    if args.world_calibration == "nominal":
        cal = XelaCalibration.nominal_for()
    elif args.world_calibration == "truth":
        cal = WorldSkin.true_calibration(world)
    else:
        input_file(args.world_calibration, "--world-calibration")
        with user_input(f"--world-calibration {args.world_calibration}"):
            cal = XelaCalibration.load(args.world_calibration)
    with Progress(console=console, transient=True) as prog:
        task = prog.add_task("presses through the world's skin", total=cfg.samples)
        try:
            rec, rot, info = collect_through_world(cfg, world, cal, hold=args.hold,
                                                   progress=lambda d, t: prog.update(task, completed=d, total=t))
        except RuntimeError as e:  # collect gave up: the presses do not come to rest on this hold
            if "presses rejected" not in str(e):
                raise
            raise UsageError(f"--hold {args.hold} --kp {args.kp:g} --kv {args.kv:g}: {e} (a soft hold lets the "
                             f"finger move under the probe; hold it stiffer, e.g. the default --kp 200)") from e
    save_recording(rec, out)
    truth = out.with_suffix(".truth.yaml")
    save_calibration(truth, cfg.module, rot, extra={"kind": "the emulated world's true rotations",
                                                    "world": str(path), "collect": cfg.to_dict(),
                                                    "world_collect": info,
                                                    "client_calibration": args.world_calibration})
    console.print(f"wrote {out} ({rec.num_frames} frames through the world's skin of {path}, hold {args.hold}: "
                  f"kp {info['kp']:g}, friction loss {info['frictionloss']:g} N·m; client calibration "
                  f"{args.world_calibration}; {info['rejected']} presses rejected and replaced) and the world's "
                  f"true rotations {truth}")
    return 0


def _fit(args) -> int:
    import numpy as np
    import torch
    from rich.console import Console
    from rich.table import Table

    from copskin.calibration.calibfile import load_calibration, save_calibration
    from copskin.calibration.orientation import FitConfig, fit_orientations, orientation_errors_deg
    from copskin.calibration.problem import prepare

    rec = _recording(args.data, "DATA")
    out = output_file(args.out, "--out")
    plots = Path(args.plots) if args.plots else out.parent
    output_dir(plots, "--plots" if args.plots else "--out")
    for name in (f"{out.stem}_loss.png", f"{out.stem}_taxels.png"):
        output_file(plots / name, "--plots" if args.plots else "--out")
    truth = None
    if args.truth:
        input_file(args.truth, "--truth")
        with user_input(f"--truth {args.truth}"):
            truth = load_calibration(args.truth)["rotations"]
        if len(truth) != rec.num_taxels:
            raise UsageError(f"--truth {args.truth}: {len(truth)} rotations, but DATA {args.data} has "
                             f"{rec.num_taxels} taxels")
    with user_input("fit settings", fields=_FIT_FLAGS):
        cfg = FitConfig(steps=args.steps, lr=args.lr, rounds=args.rounds, init=args.init,
                        learn_mapping=args.learn_mapping, learn_gain=not args.no_gain, seed=args.seed,
                        joint=args.joint, gains=args.gains, tau_noise=args.tau_noise, taxel_noise=args.taxel_noise,
                        joint_model=args.joint_model, tare_correction=not args.no_tare_correction)
        cfg.validate()
    dead = _dead_taxels(args, rec)
    with user_input("DATA"):  # the recording's own problems: no idle frames, too few contacts, ...
        prob = prepare(rec, point=args.point, contact_threshold=args.contact_threshold, dead=dead)
    if args.folds < 2:
        raise UsageError(f"--folds {args.folds}: expected >= 2 (the fit is judged on frames it was not fitted on)")
    if prob.num_samples < 2 * args.folds:
        raise UsageError(f"--folds {args.folds}: DATA {args.data} has only {prob.num_samples} contact frames")
    console = Console()
    if dead:
        live_signal = [i for i in dead if np.ptp(rec.taxel_forces[:, i]) > 0]
        console.print(f"dead taxels {', '.join(map(str, dead))} of {rec.module} (declared by "
                      f"{' and '.join(w for w, a in (('--dead', args.dead), ('--skin', args.skin)) if a)}): left out of "
                      f"the fit, written with their nominal rotations and flagged"
                      + (f"; [yellow]taxel {', '.join(map(str, live_signal))} reads a signal in this recording "
                         f"(left out all the same)[/yellow]" if live_signal else ""))
    torch.set_num_threads(1)
    from copskin.calibration.dead import expand_result
    from copskin.calibration.validation import select_and_fit

    names = CANDIDATES if args.mapping == "auto" else (args.mapping,)
    sel = select_and_fit(prob, cfg, names, folds=args.folds, seed=args.seed, accept_ratio=args.accept_ratio)
    vt = Table(title=f"{rec.module}: held-out torque RMS ({args.folds}-fold cross-validation over contact frames)")
    for c in ("mapping", "held-out (mN·m)", "nominal, same mapping (mN·m)", "noise floor (mN·m)", "verdict"):
        vt.add_column(c, justify="left" if c in ("mapping", "verdict") else "right")
    for n, sc in sel.scores.items():
        vt.add_row(n, f"{sc.rms * 1e3:.2f}", f"{sc.rms_nominal * 1e3:.2f}",
                   "?" if sc.floor is None else f"{sc.floor * 1e3:.2f}",
                   "chosen" if n == sel.chosen else ("accepted" if sc.accepted else
                                                      ("skipped (repeats configured)" if sc.skipped else "rejected")))
    console.print(vt)
    if not sel.accepted:
        return _rejected(args, rec, prob, sel, out, truth, console)
    res = sel.result
    res.angle_std_deg = sel.angle_std_deg
    res.flagged = [int(i) for i in np.nonzero((res.angle_std_deg > res.config.flag_deg)
                                               | (res.active_samples < res.config.min_samples))[0]]
    res = expand_result(res, prob)  # the whole module: declared-dead taxels nominal and flagged
    extra = {"mapping": {"sigma": res.sigma, "lam": res.lam, "gain": res.gain, "point": args.point},
             "residual_Nm": {"rms_nominal": res.rms_nominal, "rms_init": res.rms_init, "rms_after": res.rms_after,
                             "drop": res.residual_drop, "excess_drop": _finite_or_none(res.excess_drop)},
             "joint": {k: v for k, v in res.joint.items() if k != "cost"},
             "taxel_gains": None if res.taxel_gains is None else [float(x) for x in res.taxel_gains],
             "recording": {"path": str(args.data), **res.counts}, "fit": res.config.to_dict(), "seconds": res.seconds,
             "status": "accepted", "validation": sel.summary(), "dead_taxels": list(dead)}
    table = Table(title=f"{rec.module}: orientation fit on {prob.num_samples} contact frames")
    table.add_column("quantity")
    table.add_column("value", justify="right")
    table.add_row("torque RMS, nominal rotations (mN·m)", f"{res.rms_nominal * 1e3:.3f}")
    table.add_row("torque RMS, after the fit (mN·m)", f"{res.rms_after * 1e3:.3f}")
    table.add_row("residual drop", f"{res.residual_drop:.1f}×")
    if res.excess_drop is not None:
        table.add_row("drop of the residual above the idle torque noise",
                      "at the noise floor" if math.isinf(res.excess_drop) else f"{res.excess_drop:.1f}×")
    if res.joint.get("chi2") is not None:
        table.add_row("joint refinement: model / reduced χ² / iterations",
                      f"{res.joint.get('model')} / {res.joint['chi2']:.3f} / {res.joint['iterations']}")
    if res.joint.get("tare_offset_Nm") and not res.joint.get("rejected"):
        table.add_row("tare correction (mN·m, per joint; a row per tare group)",
                      "\n".join(" ".join(f"{1e3 * v:+.2f}" for v in b) for b in res.joint["tare_offset_Nm"]))
    table.add_row("force gain / σ (pitch)", f"{res.gain:.3f} / {res.sigma / prob.array.pitch:.3f}")
    table.add_row("median predicted std (deg)", f"{np.median(res.angle_std_deg):.2f}")
    table.add_row("flagged taxels", (str(res.flagged) + (f" (dead, nominal: {list(dead)})" if dead else ""))
                  if res.flagged else "none")
    if truth is not None:
        e0 = orientation_errors_deg(res.nominal_rotations, truth)
        e1 = orientation_errors_deg(res.rotations, truth)
        extra["errors_deg"] = {"nominal": {"median": float(np.median(e0)), "p95": float(np.percentile(e0, 95)),
                                           "max": float(e0.max())},
                               "fitted": {"median": float(np.median(e1)), "p95": float(np.percentile(e1, 95)),
                                          "max": float(e1.max()), "per_taxel": e1.tolist()}}
        if dead:
            el = e1[prob.live]
            extra["errors_deg"]["fitted_live"] = {"median": float(np.median(el)), "p95": float(np.percentile(el, 95)),
                                                  "max": float(el.max())}
            table.add_row("error vs truth, fitted, live taxels only: median / p95 / max (deg)",
                          f"{np.median(el):.2f} / {np.percentile(el, 95):.2f} / {el.max():.2f}")
        extra["residual_Nm"]["rms_truth"] = res.rms_at(truth)
        table.add_row("torque RMS at the true rotations (mN·m)", f"{extra['residual_Nm']['rms_truth'] * 1e3:.3f}")
        table.add_row("error vs truth, nominal: median / p95 / max (deg)",
                      f"{np.median(e0):.2f} / {np.percentile(e0, 95):.2f} / {e0.max():.2f}")
        table.add_row("error vs truth, fitted: median / p95 / max (deg)",
                      f"{np.median(e1):.2f} / {np.percentile(e1, 95):.2f} / {e1.max():.2f}")
    table.add_row("fit time (s)", f"{res.seconds:.2f}")
    console.print(table)
    extra["warnings"] = res.warnings()
    for w in extra["warnings"]:
        console.print(f"[yellow]warning: {w}[/yellow]")
    save_calibration(out, rec.module, res.rotations, angle_std_deg=res.angle_std_deg,
                     active_samples=res.active_samples, flagged=res.flagged, extra=extra)
    stem = out.stem
    p1 = plot_loss(res, plots / f"{stem}_loss.png")
    p2 = plot_taxel_errors(res, plots / f"{stem}_taxels.png", truth)
    console.print(f"wrote {out}, {p1}, {p2}")
    return 0


def _rejected(args, rec, prob, sel, out, truth, console) -> int:
    """No candidate explains held-out torques: write the *nominal* rotations with status
    ``rejected`` (:func:`.calibfile.apply_calibration` refuses the file without
    ``allow_rejected``), say why on one line of stderr, return :data:`REJECTED_EXIT`."""
    import sys

    import numpy as np

    from copskin.calibration.calibfile import save_calibration
    from copskin.calibration.orientation import orientation_errors_deg

    extra = {"status": "rejected", "rejected": sel.reasons(), "validation": sel.summary(),
             "recording": {"path": str(args.data), **prob.counts}, "dead_taxels": list(prob.dead)}
    nominal = prob.nominal_module_rotations
    if truth is not None:
        e0 = orientation_errors_deg(nominal, truth)
        extra["errors_deg"] = {"nominal": {"median": float(np.median(e0)), "p95": float(np.percentile(e0, 95)),
                                           "max": float(e0.max())}}
        console.print(f"error vs truth of the nominal rotations written: median / p95 / max "
                      f"{np.median(e0):.2f} / {np.percentile(e0, 95):.2f} / {e0.max():.2f}°")
        # what the rejected candidates would have written: their cross-validation folds' fits
        folds = {}
        for name, sc in sel.scores.items():
            fr = getattr(sc, "fold_rotations", None)
            if fr is not None and len(fr):
                med = [float(np.median(orientation_errors_deg(r, truth[prob.live]))) for r in fr]
                folds[name] = {"median_per_fold": med, "mean_of_medians": float(np.mean(med))}
        if folds:
            extra["errors_deg"]["rejected_candidates_folds"] = folds
            console.print("error vs truth of the rejected candidates' fold fits (median over taxels, mean over "
                          "folds): " + ", ".join(f"{k} {v['mean_of_medians']:.2f}°" for k, v in folds.items()))
    save_calibration(out, rec.module, nominal, flagged=prob.dead, extra=extra)
    print(f"{args._prog}: error: calibration rejected, nominal rotations kept in {out} (status 'rejected'; "
          f"apply_calibration refuses it without allow_rejected): {sel.reasons()}", file=sys.stderr)
    return REJECTED_EXIT


def _dead_taxels(args, rec) -> tuple:
    """The taxels ``--dead`` and ``--skin`` declare dead for the recording's module (sorted)."""
    import numpy as np

    from copskin.calibration.dead import check_dead, parse_dead

    dead = set()
    if args.dead is not None:
        try:
            dead |= set(check_dead(parse_dead(args.dead), rec.num_taxels, rec.module))
        except ValueError as e:
            raise UsageError(f"--dead {args.dead}: {e}") from None
    if args.skin is not None:
        from copskin.hardware.calibration import XelaCalibration

        input_file(args.skin, "--skin")
        with user_input(f"--skin {args.skin}"):
            cal = XelaCalibration.load(args.skin)
        if rec.module not in cal.layout.names:
            raise UsageError(f"--skin {args.skin}: its layout has no module {rec.module!r} (DATA {args.data})")
        sl = cal.layout.slice(rec.module)
        dead |= set(int(i) for i in np.nonzero(cal.masked[sl])[0])
    try:
        return check_dead(sorted(dead), rec.num_taxels, rec.module)
    except ValueError as e:
        raise UsageError(f"--dead/--skin: {e}") from None


def _export(args) -> int:
    input_file(args.recording, "RECORDING")
    finger = _finger(args.module)
    if args.finger != finger:
        raise UsageError(f"--finger {args.finger}: module {args.module} sits on the {finger} finger")
    if args.rotations:
        input_file(args.rotations, "--rotations")
    output_file(args.out, "--out")
    with user_input(f"RECORDING {args.recording}", (ValueError, OSError), fields={"rotations": "--rotations"}):
        rec = export_whole_hand(args.recording, args.finger, args.module, rotations=args.rotations)
    out = save_recording(rec, args.out)
    print(f"wrote {out}: {rec.num_frames} frames of {args.module} ({rec.num_taxels} taxels, taxel frames; "
          f"rotations undone: {args.rotations or 'nominal'})")
    return 0


def _align(args) -> int:
    import numpy as np
    import torch
    import yaml
    from rich.console import Console
    from rich.table import Table

    from copskin.calibration.alignment import align_mapping
    from copskin.hardware.protocol import Layout
    from copskin.hardware.recorder import read_recording
    from copskin.tactile.geometry import atomic_write_text
    from copskin.tactile.xela import allegro_right

    layout, arrays = Layout.allegro_right(), allegro_right()
    input_file(args.paired, "PAIRED")
    if args.cop:
        input_file(args.cop, "--cop")
    for m in args.modules or ():
        if m not in layout.names:
            raise UsageError(f"--modules: unknown module {m!r}; expected names from {list(layout.names)}")
    output_file(args.out, "--out")
    with user_input(f"PAIRED {args.paired}", (ValueError, OSError), fields={"path": f"PAIRED {args.paired}"}):
        paired = read_recording(args.paired)
    with user_input(f"--cop {args.cop}", (ValueError, OSError), fields={"path": f"--cop {args.cop}"}):
        ref = read_recording(args.cop) if args.cop else paired
    for name, rec, src in (("taxels", paired, f"PAIRED {args.paired}"),
                           ("cop_force", ref, f"--cop {args.cop}" if args.cop else f"PAIRED {args.paired}"),
                           ("cop_point", ref, f"--cop {args.cop}" if args.cop else f"PAIRED {args.paired}")):
        if name not in rec.data:
            raise UsageError(f"{src}: no {name!r} dataset")
    if paired.rows != ref.rows:
        raise UsageError(f"--cop {args.cop}: {ref.rows} rows, but {args.paired} has {paired.rows}; the files "
                         f"must be row-aligned (the same rollout)")
    torch.set_num_threads(1)
    taxels = np.asarray(paired["taxels"], dtype=np.float64)
    cf, cp = np.asarray(ref["cop_force"], dtype=np.float64), np.asarray(ref["cop_point"], dtype=np.float64)
    if taxels.shape[1:] != (layout.num_taxels, 3) or cf.shape[1:] != (len(layout.names), 3) or cp.shape != cf.shape:
        raise UsageError(f"PAIRED {args.paired}" + (f" / --cop {args.cop}" if args.cop else "") + ": expected taxels (T, {layout.num_taxels}, 3) and cop_force/cop_point (T, "
                         f"{len(layout.names)}, 3); got {taxels.shape}, {cf.shape}, {cp.shape}")
    modules = args.modules or [m for k, m in enumerate(layout.names) if (np.linalg.norm(cf[:, k], axis=1) > 0).any()]
    table = Table(title=f"mapping alignment ({'normal-only' if args.normal_only else 'full'} force)")
    for c in ("module", "contacts", "σ (pitch)", "λ", "force RMSE (N)", "point RMSE (mm)"):
        table.add_column(c, justify="left" if c == "module" else "right")
    out = {"schema": "copskin.mapping_alignment/1", "paired": str(args.paired), "cop": str(args.cop or args.paired),
           "normal_only": bool(args.normal_only), "modules": {}, "skipped": {}}
    for m in modules:
        k = layout.names.index(m)
        keep = np.linalg.norm(cf[:, k], axis=1) > 0
        if keep.sum() < args.min_contacts:
            out["skipped"][m] = f"{int(keep.sum())} contact rows (< {args.min_contacts})"
            continue
        arr = arrays[m]
        r = align_mapping(arr, torch.from_numpy(taxels[keep][:, layout.slice(m)]), torch.from_numpy(cf[keep, k]),
                          torch.from_numpy(cp[keep, k]), normal_only=args.normal_only, steps=args.steps)
        out["modules"][m] = {"contacts": int(keep.sum()), "sigma": r.sigma, "sigma_per_pitch": r.sigma / arr.pitch,
                             "lam": r.lam, "eps": r.eps, "force_rmse_N": [r.force_rmse_before, r.force_rmse_after],
                             "point_rmse_m": [r.point_rmse_before, r.point_rmse_after]}
        table.add_row(m, str(int(keep.sum())), f"{r.sigma / arr.pitch:.3f}", f"{r.lam:.4f}",
                      f"{r.force_rmse_before:.4f} → {r.force_rmse_after:.4f}",
                      f"{r.point_rmse_before * 1e3:.2f} → {r.point_rmse_after * 1e3:.2f}")
    if not out["modules"]:
        raise UsageError(f"--min-contacts {args.min_contacts}: no module of PAIRED {args.paired} has that many "
                         f"contact rows to align ({', '.join(f'{m}: {w}' for m, w in out['skipped'].items()) or 'none in contact'})")
    console = Console()
    console.print(table)
    for m, why in out["skipped"].items():
        console.print(f"[yellow]skipped {m}: {why}[/yellow]")
    atomic_write_text(args.out, yaml.safe_dump(out, sort_keys=False))
    console.print(f"wrote {args.out}")
    return 0


def _finite_or_none(x):
    import math

    return None if x is None or not math.isfinite(x) else float(x)


def _delay(args) -> int:
    import numpy as np

    rec = _recording(args.data, "DATA")
    ref = np.linalg.norm(rec.tau - np.median(rec.tau, axis=0), axis=1)
    sig = np.linalg.norm(rec.taxel_forces, axis=-1).max(axis=1)
    t, a = resample_uniform(rec.time, ref)
    _, b = resample_uniform(rec.time, sig)
    est = estimate_delay(a, b, float(t[1] - t[0]), max_lag=args.max_lag)
    print(f"tactile delay behind joint torques: {est.delay * 1e3:.1f} ms (correlation peak {est.peak:.2f}, "
          f"grid step {est.dt * 1e3:.1f} ms)")
    return 0


def run(args: argparse.Namespace) -> int:
    # a user error is a copskin.errors.UsageError, reported by copskin.cli.main
    return {"collect": _collect, "fit": _fit, "apply": apply, "gains": gains, "export": _export, "align": _align,
            "delay": _delay}[args.action](args)
