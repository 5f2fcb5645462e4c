"""``copskin sysid``: probe plans, simulated recordings, actuator identification.

    copskin sysid probe --out plan.h5 [--joints index] [--kp 3.0 --kv 0.1] [--sequential]
    copskin sysid simulate plan.h5 --out recording.h5 [--noise 0.001] [--hidden-seed 1]
    copskin sysid record plan.h5 --world emulator --out recording.h5 [--world-config real.yaml]
    copskin sysid fit recording.h5 --method lsq|cmaes|bo --out actuators.yaml [--plot fig.png]

``probe`` writes the targets a real hand plays (its recorder adds ``q``; ``docs/sysid.md``);
``simulate`` plays a plan on a simulated hand with hidden per-joint parameters (and writes
them next to the recording as ``<out>.truth.yaml``); ``record --world emulator`` plays it on
the emulated world's hand (``docs/world.md``; its true servos go to ``<out>.truth.yaml``); ``fit`` identifies the parameters and
writes the actuator file the tasks load for those gains.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from copskin.errors import (UsageError, input_file, nonnegative_float, output_file, positive_float, positive_int,
                            user_input)

from copskin.sysid.actuators import ActuatorFile, load_actuators, save_actuators
from copskin.sysid.identify import DEFAULT_BUDGET, NOISE_WARN_RATIO, FitConfig, fit, fit_with_delay, parameter_std
from copskin.sysid.plot import plot_fit
from copskin.sysid.probes import DEFAULT_KINDS, ProbeConfig, make_plan, resolve_joints
from copskin.sysid.recording import read_recording, write_plan, write_recording
from copskin.sysid.simulate import hidden_dynamics, simulate_recording
from copskin.sysid.space import IDENTIFIABLE

__all__ = ["add_arguments", "run", "REJECTED_EXIT"]

#: exit code of a rejected fit (as ``copskin calibrate fit``)
REJECTED_EXIT = 3


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="action", metavar="ACTION", required=True)
    p = sub.add_parser("probe", help="write a probe plan (targets over time) as HDF5")
    p.add_argument("--out", required=True, help="plan file (.h5)")
    p.add_argument("--joints", default=None, help="joints or fingers, comma-separated (default all 16)")
    p.add_argument("--kp", type=positive_float, default=3.0, help="P gain the hand plays the plan with (default 3.0)")
    p.add_argument("--kv", type=nonnegative_float, default=0.1, help="D gain the hand plays the plan with (default 0.1)")
    p.add_argument("--rate", type=positive_float, default=200.0, help="target rate (Hz)")
    p.add_argument("--kinds", default=",".join(DEFAULT_KINDS),
                   help=f"probes per joint in order, comma-separated, repeats allowed (default {','.join(DEFAULT_KINDS)})")
    p.add_argument("--sequential", action="store_true", help="one joint at a time (default: fingers in parallel)")
    p.add_argument("--config", default=None, help="ProbeConfig YAML (fields override the defaults)")

    s = sub.add_parser("simulate", help="play a plan on a simulated hand with hidden parameters")
    s.add_argument("plan", help="plan file (.h5)")
    s.add_argument("--out", required=True, help="recording file (.h5)")
    s.add_argument("--noise", type=nonnegative_float, default=1e-3, help="measurement noise, rad (default 0.001)")
    s.add_argument("--seed", type=int, default=0, help="noise seed")
    s.add_argument("--hidden-seed", type=int, default=1, help="seed of the hidden per-joint parameters")
    s.add_argument("--command-delay", type=nonnegative_float, default=0.0,
                   help="s between a target and its effect on the simulated hand (hidden; fit it with --fit-delay)")

    r = sub.add_parser("record", help="play a plan on a hand and record it (today: the emulated world's hand)")
    r.add_argument("plan", help="plan file (.h5)")
    r.add_argument("--out", required=True, help="recording file (.h5)")
    r.add_argument("--world", choices=("emulator",), required=True,
                   help="the hand: 'emulator' (the hand of copskin eval --world emulator: its servos, command "
                        "delay, joint latency and noise from --world-config); no real-hand driver ships yet")
    r.add_argument("--world-config", default=None,
                   help="world file (default copskin/hardware/data/real.yaml, docs/world.md)")
    r.add_argument("--hand-config", default=None, help="HandConfig YAML: the hand's mounting during the probes")
    r.add_argument("--lead-in", type=nonnegative_float, default=1.0,
                   help="s the plan's first targets are held before its clock starts (default 1)")
    r.add_argument("--trial", type=int, default=0, help="the world's noise seed offset")

    f = sub.add_parser("fit", help="identify per-joint actuator parameters from a recording")
    f.add_argument("recording", help="recording file (.h5)")
    f.add_argument("--out", required=True, help="actuator file to write (.yaml)")
    f.add_argument("--method", choices=("lsq", "cmaes", "bo"), default="lsq",
                   help="lsq (default; reaches the noise floor); cmaes and bo are for comparison only: at their "
                        "default budgets their parameters can end worse than the nominal start (docs/sysid.md)")
    f.add_argument("--joints", default=None, help="joints to fit (default: the probed ones)")
    f.add_argument("--parameters", default="kp,kv,damping,frictionloss",
                   help="comma-separated, from kp,kv,frictionloss,armature,damping (default kp,kv,damping,frictionloss: "
                        "the default plan saturates the servos' torque, where the servo's kv and the passive damping "
                        "act differently; docs/sysid.md)")
    f.add_argument("--armature", action="store_true", help="also fit armature")
    f.add_argument("--mode", choices=("all", "joint"), default="all", help="all joints at once or one at a time")
    f.add_argument("--budget", type=positive_int, default=None, help="rollouts (default lsq 400, cmaes 1000, bo 300)")
    f.add_argument("--seed", type=int, default=0)
    f.add_argument("--threads", type=positive_int, default=None)
    f.add_argument("--replay", choices=("continuous", "segments"), default="continuous")
    f.add_argument("--samples", choices=("all", "probed"), default="all",
                   help="the samples each joint is fitted on: all of the recording (default; maximum likelihood "
                        "for white noise) or only those of the segments that probe it")
    f.add_argument("--command-delay", type=nonnegative_float, default=0.0, help="s from a target to its effect")
    f.add_argument("--fit-delay", type=positive_float, default=None, metavar="MAX_S",
                   help="also identify the command delay: fit at every simulation timestep from 0 to MAX_S and "
                        "keep the best (each fit gets the full budget)")
    f.add_argument("--hand-config", default=None, help="HandConfig YAML: the hand's mounting during the probes")
    f.add_argument("--plot", default=None, help="write the before/after figure (PNG)")
    f.add_argument("--truth", default=None, help="actuator file of the true parameters (simulated recordings)")
    f.add_argument("--accept-ratio", type=positive_float, default=None,
                   help="accept a fit whose RMS residual is at most this times the recording's measurement noise "
                        "(default 1.5); otherwise, or when the fit does not improve on the nominal model, it is "
                        "rejected: the nominal parameters are written with status 'rejected' (the tasks skip the "
                        "file) and the exit code is 3")


def _yaml_file(path, flag: str) -> dict:
    """A YAML mapping the user named by ``flag`` (empty file: ``{}``)."""
    import yaml

    input_file(path, flag)
    with user_input(f"{flag} {path}", (ValueError, OSError, yaml.YAMLError)):
        doc = yaml.safe_load(Path(path).read_text()) or {}
    if not isinstance(doc, dict):
        raise UsageError(f"{flag} {path}: expected a YAML mapping of fields, got a {type(doc).__name__}")
    return doc


_PROBE_FLAGS = {"joints": "--joints", "kinds": "--kinds", "rate": "--rate", "kp": "--kp", "kv": "--kv"}
_FIT_FLAGS = {"joints": "--joints", "parameters": "--parameters", "method": "--method", "mode": "--mode",
              "budget": "--budget"}


def _probe(args, console) -> int:
    output_file(args.out, "--out")
    with user_input(f"--config {args.config}" if args.config else "probe settings", fields=_PROBE_FLAGS):
        base = ProbeConfig.from_dict(_yaml_file(args.config, "--config")) if args.config else ProbeConfig()
        over = dict(kp=args.kp, kv=args.kv, rate=args.rate, kinds=[k for k in args.kinds.split(",") if k])
        if args.joints:
            over["joints"] = args.joints
        if args.sequential:
            over["parallel_fingers"] = False
        ProbeConfig.from_dict({**base.to_dict(), **over}).validate()
    plan = make_plan(base, **over)
    write_plan(args.out, plan)
    kinds = {}
    for s in plan.segments:
        kinds[s.kind] = kinds.get(s.kind, 0) + 1
    console.print(f"wrote {args.out}: {len(plan.time)} targets at {plan.config.rate:g} Hz, {plan.duration:.1f} s, "
                  f"{len(plan.segments)} probes {kinds}, gains kp={plan.config.kp:g} kv={plan.config.kv:g}")
    return 0


def _outputs(out) -> Path:
    """Check ``--out`` and the ``.truth.yaml`` written beside it (the hidden parameters); returns
    the latter's path."""
    output_file(out, "--out")
    truth = Path(str(out).removesuffix(".h5") + ".truth.yaml")
    output_file(truth, "--out (its .truth.yaml)")
    return truth


def _simulate(args, console) -> int:
    input_file(args.plan, "PLAN")
    truth = _outputs(args.out)
    with user_input(f"PLAN {args.plan}", fields={"path": "PLAN"}):
        plan = read_recording(args.plan, require_q=False)
    true = hidden_dynamics(plan.kp, plan.kv, seed=args.hidden_seed)
    rec = simulate_recording(plan, true, noise=args.noise, seed=args.seed, command_delay=args.command_delay)
    write_recording(args.out, rec)
    save_actuators(truth, ActuatorFile(plan.kp, plan.kv, true, plan.probed_joints(), ("kp", "kv", "frictionloss"),
                                       0.005, {"simulated": True, "hidden_seed": args.hidden_seed,
                                               "command_delay_s": args.command_delay}))
    console.print(f"wrote {args.out} ({len(rec.time)} samples, noise {args.noise:g} rad"
                  + (f", command delay {1e3 * args.command_delay:g} ms" if args.command_delay else "") + f") and {truth}")
    return 0


def _record(args, console) -> int:
    from copskin.hardware.playback import hand_world, play_plan, world_truth
    from copskin.hardware.world import WorldHand
    from copskin.hardware.world_config import WorldConfig, default_world_path

    input_file(args.plan, "PLAN")
    truth = _outputs(args.out)
    world_path = args.world_config or default_world_path()
    input_file(world_path, "--world-config")
    with user_input(f"--world-config {world_path}"):
        world_cfg = WorldConfig.load(world_path)
    hand = _yaml_file(args.hand_config, "--hand-config") if args.hand_config else None
    with user_input(f"PLAN {args.plan}", fields={"path": "PLAN"}):
        plan = read_recording(args.plan, require_q=False)
        if plan.q is not None:
            raise ValueError("expected a probe plan (copskin sysid probe), got a recording with q")
    hand = hand if hand is not None else plan.hand_config
    with user_input(f"--world-config {world_path}"):
        true = world_truth(world_cfg, plan.kp, plan.kv)
        world = hand_world(world_cfg, plan.kp, plan.kv, plan.q_target[0], hand_config=hand, trial=args.trial)
    import yaml

    rec = play_plan(plan, WorldHand(world), world.clock, world.sleep, lead_in=args.lead_in, hand_config=hand,
                    attrs={"world": "emulator", "world_config": yaml.safe_dump(world_cfg.to_dict(), sort_keys=False),
                           "world_trial": int(args.trial)})
    write_recording(args.out, rec)
    a, j = world_cfg.actuators, world_cfg.joints
    save_actuators(truth, ActuatorFile(plan.kp, plan.kv, true, plan.probed_joints(),
                                       ("kp", "kv", "damping", "frictionloss"), world.dt,
                                       {"world": str(world_path), "command_delay_s": a.command_delay_s,
                                        "joint_delay_s": j.delay_s, "joint_noise_rad": j.noise_rad}))
    console.print(f"wrote {args.out} ({len(rec.time)} samples through the emulated hand of {world_path}: servos kp "
                  f"x{a.kp_scale:g}, kv x{a.kv_scale:g}, damping x{a.damping_scale:g}, friction loss "
                  f"x{a.frictionloss_scale:g}, command delay {1e3 * a.command_delay_s:g} ms, joints "
                  f"{1e3 * j.delay_s:g} ms late with {1e3 * j.noise_rad:g} mrad noise) and its true actuators {truth}")
    return 0


def _fit(args, console) -> int:
    import numpy as np
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
    from rich.table import Table

    input_file(args.recording, "RECORDING")
    output_file(args.out, "--out")
    if args.plot:
        output_file(args.plot, "--plot")
    params = [p for p in args.parameters.split(",") if p]
    if args.armature and "armature" not in params:
        params.append("armature")
    bad = [p for p in params if p not in IDENTIFIABLE]
    if bad or not params or len(set(params)) != len(params):
        raise UsageError(f"--parameters {args.parameters}: expected distinct names from {list(IDENTIFIABLE)}")
    hand = _yaml_file(args.hand_config, "--hand-config") if args.hand_config else None
    truth = None
    if args.truth:
        input_file(args.truth, "--truth")
        with user_input(f"--truth {args.truth}"):
            truth = load_actuators(args.truth).dynamics
    with user_input(f"RECORDING {args.recording}", fields={"path": "RECORDING"}):
        rec = read_recording(args.recording)
    with user_input("fit settings", fields=_FIT_FLAGS):
        if args.joints:
            probed = set(rec.probed_joints())
            unprobed = [j for j in resolve_joints(args.joints) if j not in probed]
            if unprobed and not any(not seg.joints for seg in rec.segments):
                raise UsageError(f"--joints {args.joints}: {unprobed} not probed in {args.recording} (probed: "
                                 f"{list(rec.probed_joints())})")
        cfg = FitConfig(method=args.method, parameters=params, joints=args.joints, mode=args.mode,
                        budget=args.budget, seed=args.seed, threads=args.threads, replay=args.replay,
                        samples=args.samples, command_delay=args.command_delay, hand_config=hand)
        cfg.validate()
    total = args.budget or DEFAULT_BUDGET[args.method]
    with Progress(TextColumn("{task.description}"), BarColumn(), TextColumn("{task.completed}/{task.total} rollouts"),
                  TextColumn("RMS {task.fields[rms]:.3f} mrad"), TimeElapsedColumn(), console=console,
                  transient=True) as prog:
        task = prog.add_task(f"fit ({args.method})", total=total, rms=float("nan"))
        tick = lambda n, best: prog.update(task, completed=min(n, total), rms=1e3 * best ** 0.5)  # noqa: E731
        if args.fit_delay is not None:
            step = float((hand or rec.hand_config or {}).get("timestep", 0.005))
            grid = [k * step for k in range(int(args.fit_delay / step + 1e-9) + 1)]
            res = fit_with_delay(rec, cfg, delays=grid, progress=tick)
        else:
            res = fit(rec, cfg, progress=tick)
    std = None
    if res.noise:  # the fit's error bars: the Cramer-Rao bound at the fitted parameters (n + 1 rollouts)
        std = 100 * parameter_std(rec, res.dynamics, joints=res.space.joints, parameters=res.space.names,
                                  noise=res.noise, samples=cfg.samples, command_delay=res.config.command_delay,
                                  replay=cfg.replay, hand_config=hand, threads=cfg.threads)
    table = Table(title=f"identified actuators ({args.method}, {res.rollouts} rollouts, {res.seconds:.1f} s)")
    table.add_column("joint")
    for p in res.space.names:
        table.add_column(p, justify="right")
        if std is not None:
            table.add_column("±1σ %", justify="right")
        if truth is not None:
            table.add_column("err %", justify="right")
    vals = res.values()
    tv = res.space.values(truth) if truth is not None else None
    # kv and the passive damping act alike (docs/sysid.md §4): with kv fitted and damping not,
    # the identifiable quantity is kv + damping, so compare that too
    eff = None
    if tv is not None and "kv" in res.space.names and "damping" not in res.space.names:
        from copskin.robot.hand_data import JOINT_NAMES

        cols = [JOINT_NAMES.index(j) for j in res.space.joints]
        d_fit, d_true = res.dynamics.per_joint()["damping"][cols], truth.per_joint()["damping"][cols]
        if not np.allclose(d_fit, d_true):
            kvi = res.space.names.index("kv")
            eff = 100 * ((vals[:, kvi] + d_fit) / (tv[:, kvi] + d_true) - 1)
            table.add_column("kv+damping err %", justify="right")
    for i, j in enumerate(res.space.joints):
        cells = []
        for k in range(len(res.space.names)):
            cells.append(f"{vals[i, k]:.4g}")
            if std is not None:
                cells.append(f"{std[i, k]:.2f}")
            if tv is not None:
                cells.append(f"{100 * (vals[i, k] / tv[i, k] - 1):+.2f}")
        if eff is not None:
            cells.append(f"{eff[i]:+.2f}")
        table.add_row(j, *cells)
    console.print(table)
    if std is not None:
        console.print("±1σ: the Cramér-Rao bound at the identified parameters for the recording's noise (white "
                      "noise, the model right): what these data pin each parameter to, not a measured error")
    if eff is not None:
        console.print("kv+damping: the fitted kv plus the damping it assumed, against the truth's kv + damping "
                      "(the two act alike; only their sum is identifiable)")
    console.print(f"RMS error {res.rms_before_mrad:.3f} mrad (nominal) → {res.rms_after_mrad:.3f} mrad "
                  f"({res.rms_after_mrad / res.noise_mrad:.2f}x the measurement noise {res.noise_mrad:.3f} mrad)"
                  if res.noise_mrad else f"RMS error {res.rms_before_mrad:.3f} mrad (nominal) → {res.rms_after_mrad:.3f} mrad")
    if res.delay_scan:
        console.print("command delay scan (ms: J in mrad²): " + ", ".join(
            f"{1e3 * d:.0f}: {1e6 * c:.3f}" for d, c in res.delay_scan)
            + f"; identified {1e3 * res.config.command_delay:.0f} ms")
    for w in res.warnings():
        console.print(f"[yellow]warning: {w}[/yellow]")
    timestep = float((hand or rec.hand_config or {}).get("timestep", 0.005))
    reasons = res.rejections(args.accept_ratio or NOISE_WARN_RATIO)
    status = {"status": "rejected", "rejected": reasons,
              "fitted": {p: vals[:, k].tolist() for k, p in enumerate(res.space.names)}} if reasons else \
        {"status": "accepted"}
    save_actuators(args.out, ActuatorFile(
        rec.kp, rec.kv, res.nominal if reasons else res.dynamics, res.space.joints, res.space.names, timestep,
        {**status, "accept_ratio": args.accept_ratio or NOISE_WARN_RATIO, "method": args.method, "rms_before_mrad": res.rms_before_mrad, "rms_after_mrad": res.rms_after_mrad,
         "rollouts": res.rollouts, "seconds": res.seconds, "recording": str(args.recording),
         "noise_mrad": res.noise_mrad, "warnings": res.warnings(), "command_delay_s": res.config.command_delay,
         "delay_scan": res.delay_scan,
         "std_pct": None if std is None else {p: std[:, k].tolist() for k, p in enumerate(res.space.names)},
         "config": cfg.to_dict()}))
    if args.plot:
        plot_fit(rec, res.nominal, res.dynamics, args.plot, hand_config=hand)
        console.print(f"wrote {args.plot}")
    if reasons:
        print(f"{args._prog}: error: fit rejected, nominal parameters kept in {args.out} (status 'rejected'; the "
              f"tasks skip it): {'; '.join(reasons)}", file=sys.stderr)
        return REJECTED_EXIT
    console.print(f"wrote {args.out} (gains kp={rec.kp:g}, kv={rec.kv:g})")
    return 0


def run(args) -> int:
    from rich.console import Console

    console = Console()
    return {"probe": _probe, "simulate": _simulate, "record": _record, "fit": _fit}[args.action](args, console)
