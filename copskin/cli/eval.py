"""``copskin eval RUN [RUN ...]``: the paper's evaluation protocol on trained runs.

For each run (its newest checkpoint unless ``--checkpoint``), every condition of the task's
protocol (:mod:`copskin.rl.protocol`) runs ``--trials`` trials. Written atomically into
``<run>/eval/``: ``results.json`` (config, per-trial outcomes, summary rows), ``results.csv``
(summary rows) and ``tables.md``; with several runs, the combined tables (runs of the same
representation and architecture pooled over seeds, one row each, as the paper's tables)
go to ``--out`` (default: the first run's parent directory, ``eval.{md,csv,json}``). With
``--out`` each run's files go to ``<out>/<task>/<run>/`` instead of ``<run>/eval/`` (an
evaluation under ``--set`` then leaves the run's own one as it is). A shipped policy
(``policies/<task>/<obs>/``, :func:`is_shipped`) keeps its committed ``eval/``: its results go
to ``<--out or eval_out>/<task>/<obs>/``.

Tables (markdown): balancing — time-to-fall (s, mean ± std) per evaluation ball and overall;
insertion — success rate and completion time (s, mean ± std of successful trials) per shape
and overall, and the overall success under OOD initialisation, 40 % masked taxels and the
unmasked taxel round trip (``roundtrip``, the masked condition's reference). The episode cap
of the evaluation (the task config's ``eval_cap_s``: balancing 20 s, insertion 30 s) is
recorded as ``eval_cap_s`` in the JSON and under the tables. ``--set KEY=VALUE`` overrides
the task config of every condition (on top of the run's ``task_overrides``), e.g. ``--set
eval_cap_s=40``.

``--world emulator`` runs the same protocol (seeds, cap, metric) through the deployment stack
instead of the simulator (:mod:`copskin.hardware.world_eval`) — balancing's evaluation balls
(``--ball`` picks some), insertion's nominal, OOD-init and masked conditions per shape
(``--shape`` and ``--group`` pick some): an
emulated "real" world described by ``--world-config`` (default
``copskin/hardware/data/real.yaml``, :mod:`copskin.hardware.world_config`), the emulator's XELA
server, the client with ``--world-calibration``, CoP, the exported ONNX policy and the safety
layer. Each policy directory needs ``policy.onnx`` and ``policy.yaml``; results go to
``--out``, by default balancing's to ``<dir>/eval/world_<name>.{json,md}`` (next to — never
over — the simulator's ``results.json``) and insertion's to ``eval_out/insertion/<obs>/``; the
table puts the simulator's results and the world's side by side.
"""

from __future__ import annotations

from pathlib import Path

import torch

from copskin import tasks
from copskin.cli._args import add_cop_estimator, key_values
from copskin.errors import UsageError, input_file, output_dir, positive_int, user_input
from copskin.rl.config import RunConfig, check_run_dirs
from copskin.rl.evaluate import evaluate_run, evaluate_runs, markdown_tables
from copskin.rl.protocol import protocol_for
from copskin.rl.runner import task_name

__all__ = ["add_arguments", "run"]


def add_arguments(p) -> None:
    p.add_argument("runs", nargs="+", metavar="RUN", help="run directories (with run.yaml and model_<k>.pt)")
    p.add_argument("--trials", type=positive_int, default=10, help="trials per condition (default 10, as the paper)")
    p.add_argument("--checkpoint", default=None, help="a checkpoint file (single run; default: the newest)")
    p.add_argument("--out", default=None,
                   help="where the results go: each run's under OUT/<task>/<run>/ (default: <run>/eval/; a "
                        "shipped policy's, whose committed eval/ is never overwritten, eval_out/<task>/<obs>/) "
                        "and the pooled tables of several runs (default: the first run's parent)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="task config override for every condition (YAML value), e.g. --set eval_cap_s=40")
    p.add_argument("--world", choices=("sim", "emulator"), default="sim",
                   help="'sim': the training simulator (default); 'emulator': through the deployment stack in the "
                        "emulated real world (docs/world.md)")
    p.add_argument("--world-config", default=None, metavar="YAML",
                   help="with --world emulator: the world's gap (default copskin/hardware/data/real.yaml)")
    p.add_argument("--world-calibration", default="truth", metavar="truth|nominal|YAML",
                   help="with --world emulator: the skin calibration the client uses: 'truth' (the emulated skin's "
                        "true file), 'nominal' (none), or a calibration YAML (hw check / calibrate fit)")
    add_cop_estimator(p, "with --world emulator: ")
    p.add_argument("--observation", choices=("deploy", "oracle"), default="deploy",
                   help="with --world emulator: 'deploy' (taxels -> CoP, the hardware path) or 'oracle' (the "
                        "simulator's contact observation of the world's true state: a diagnostic)")
    p.add_argument("--ball", action="append", default=None, metavar="NAME",
                   help="with --world emulator, balancing: only these balls (repeatable; default all)")
    p.add_argument("--shape", action="append", default=None, metavar="NAME",
                   help="with --world emulator, insertion: only these shapes (repeatable; default all six)")
    p.add_argument("--group", action="append", default=None, metavar="NAME",
                   help="with --world emulator: only these protocol groups (repeatable; insertion: nominal, ood, "
                        "masked, default all three; balancing: balls)")


def run(args) -> int:
    from rich.console import Console

    if getattr(args, "world", "sim") == "emulator":
        return _run_world(args)
    check_run_dirs(args.runs, checkpoint=args.checkpoint)
    if args.out is not None:
        output_dir(args.out, "--out")
    over = key_values(getattr(args, "set", []), "--set")
    if over:
        for r in args.runs:  # the run's task config under --set: checked before any rollout
            cfg = RunConfig.load(Path(r) / "run.yaml")
            with user_input("--set"):
                tasks.make_config(task_name(cfg.task), num_envs=1, **{**cfg.task_overrides, **over})
    console = Console()
    if args.checkpoint is not None:
        res = evaluate_run(args.runs[0], trials=args.trials, checkpoint=args.checkpoint, console=console,
                           overrides=over, out=args.out)
        console.print(markdown_tables([res]))
        return 0
    _, md = evaluate_runs(args.runs, trials=args.trials, out=args.out, console=console, overrides=over)
    console.print(md)
    return 0


def _run_world(args) -> int:
    """``copskin eval ... --world emulator`` (module docstring); every argument checked first."""
    import yaml
    from rich.console import Console

    from copskin.hardware.world_config import WorldConfig, default_world_path
    from copskin.hardware.world_eval import CALIBRATIONS, evaluate_in_world, world_tables
    from copskin.hardware.world_tasks import WORLD_TASKS

    if args.checkpoint is not None:
        raise UsageError("--checkpoint: not with --world emulator (the world runs the exported policy.onnx)")
    dirs = check_run_dirs(args.runs, need_checkpoint=False, need=("policy.onnx", "policy.yaml"))
    torch.set_num_threads(1)  # the deploy loop's tensors are tiny: as copskin deploy
    kinds = {}
    for d, r in zip(dirs, args.runs):
        task = RunConfig.load(d / "run.yaml").task
        if task not in WORLD_TASKS:
            raise UsageError(f"RUN {r}: task {task!r}; --world emulator runs the tasks {sorted(WORLD_TASKS)}")
        kinds[task] = r
    if len(kinds) > 1:
        raise UsageError(f"RUN: --world emulator evaluates runs of one task at a time, got {sorted(kinds)} "
                         f"({', '.join(kinds.values())})")
    wt = WORLD_TASKS[next(iter(kinds))]
    picked = {"--ball": args.ball, "--shape": getattr(args, "shape", None)}
    for flag, val in picked.items():
        if val and flag != wt.option:
            raise UsageError(f"{flag}: not for a {wt.name} policy (its conditions are chosen with {wt.option})")
    path = default_world_path() if args.world_config is None else input_file(args.world_config, "--world-config")
    with user_input(f"--world-config {path}", (ValueError, TypeError, yaml.YAMLError)):
        world = WorldConfig.load(path)
    cal = args.world_calibration
    if cal not in CALIBRATIONS:  # a file: checked here, loaded (again) by the evaluation, named in its output
        from copskin.hardware.calibration import XelaCalibration

        input_file(cal, "--world-calibration")
        with user_input(f"--world-calibration {cal}", (ValueError, KeyError, TypeError, yaml.YAMLError)):
            XelaCalibration.load(cal)
    if args.out is not None:
        output_dir(args.out, "--out")
    over = key_values(getattr(args, "set", []), "--set")

    for d in dirs:
        with user_input("--set"):
            proto = protocol_for(wt.name, task_overrides={**RunConfig.load(d / "run.yaml").task_overrides, **over})
    chosen, groups = picked[wt.option], getattr(args, "group", None)
    if chosen or groups:
        conds = wt.conditions(proto, args.observation)
        for flag, val, names in ((wt.option, chosen, [c.name.split("/")[-1] for c in conds]),
                                 ("--group", groups, [c.group for c in conds])):
            names = list(dict.fromkeys(names))
            bad = [b for b in val or () if b not in names]
            if bad:
                raise UsageError(f"{flag} {bad[0]}: expected one of {names}")
        # a shape (ball) is picked in every group run; a group with all its shapes
        chosen = [c.name for c in conds if (not chosen or c.name.split("/")[-1] in chosen)
                  and (not groups or c.group in groups)]
    console = Console()
    results = []
    for d, r in zip(dirs, args.runs):
        with user_input(f"RUN {r}", (ValueError,)):
            sim_path = d / "eval" / "results.json"
            import json as _json

            sim_trials = _json.loads(sim_path.read_text())["trials_per_condition"] if sim_path.is_file() else 10
            if args.trials > sim_trials:
                raise ValueError(f"--trials {args.trials}: at most the simulator's {sim_trials} trials per condition "
                                 f"(eval/results.json), so every trial is paired")
        res = evaluate_in_world(d, world, trials=args.trials, calibration=cal, overrides=over, console=console,
                                out=args.out, conditions=chosen, cop_method=args.cop_method,
                                observation=args.observation, cop_normal=args.cop_normal)
        results.append(res)
        console.print(f"wrote {res['written']['json']}")
    console.print(world_tables(results))
    return 0
