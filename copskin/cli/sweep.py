"""``copskin sweep``: representations × seeds for one task, each run an independent command.

Runs sequentially here (``copskin train ...`` in a subprocess per run, so a crash or a kill
loses at most the run in progress, and a finished run is skipped on the next invocation);
``--print`` writes the commands instead, one per line, for a cluster to launch in parallel.
A run that already has checkpoints but fewer than the requested iterations is resumed.
"""

from __future__ import annotations

import json
import shlex
import subprocess
import sys
from pathlib import Path

from copskin.cli import train as train_cli
from copskin.errors import Parser, UsageError, output_dir, positive_int
from copskin.rl.sweep import done_iterations, sweep_commands
from copskin.tactile.representations import REPRESENTATIONS

__all__ = ["add_arguments", "run"]


def _train_args_parser():
    class TrainArgs(Parser):
        def error(self, message):  # a bad TRAIN_ARGS is the sweep's error, reported once by copskin.cli
            raise UsageError(f"TRAIN_ARGS: {message}")

    return TrainArgs(prog="copskin train")


def add_arguments(p) -> None:
    p.add_argument("--task", default="balance")
    p.add_argument("--obs", nargs="+", default=["cop", "vec", "taxel", "bin", "base"], choices=REPRESENTATIONS,
                   metavar="OBS", help=f"representations, from {' '.join(REPRESENTATIONS)}")
    p.add_argument("--seeds", nargs="+", type=int, default=[0, 1])
    p.add_argument("--iterations", type=positive_int, required=True, help="iterations per run")
    p.add_argument("--out", default="runs")
    p.add_argument("--print", action="store_true", help="print the commands, run nothing")
    p.add_argument("train_args", nargs="*", metavar="-- TRAIN_ARGS",
                   help="further copskin train arguments after --, e.g. -- --arch mlp --history 5 --num-envs 64")


def run(args) -> int:
    from rich.console import Console

    extra = list(args.train_args)
    # the runs' own `copskin train` command lines, checked here so that a typo fails now, not at run 1
    for bad in ("--task", "--obs", "--seed", "--out", "--iterations", "--resume", "--run-dir"):
        if bad in extra:
            raise UsageError(f"TRAIN_ARGS {bad}: set by the sweep itself (use the sweep's own --task, --obs, "
                             f"--seeds, --out, --iterations)")
    output_dir(args.out, "--out")
    train_cli.check_task(args.task)
    train_parser = _train_args_parser()
    train_cli.add_arguments(train_parser)
    for o in args.obs:
        ns = train_parser.parse_args(["--task", args.task, "--obs", o, "--iterations", str(args.iterations), *extra])
        try:
            train_cli.config_from_args(ns)
        except UsageError as exc:
            raise UsageError(f"TRAIN_ARGS: {exc}") from exc
    console = Console()
    cmds = sweep_commands(args.task, args.obs, args.seeds, args.out, extra)
    log = Path(args.out) / f"sweep_{args.task.split(':')[-1]}.jsonl"
    for run_dir, argv in cmds:
        done = done_iterations(run_dir)
        if done >= args.iterations:
            console.print(f"[dim]skip {run_dir} ({done} iterations done)[/dim]")
            continue
        if done:
            argv = ["train", "--resume", str(run_dir), "--iterations", str(args.iterations - done)]
        else:
            argv = argv + ["--iterations", str(args.iterations)]
        cmd = [sys.executable, "-m", "copskin", *argv]
        if args.print:
            print(shlex.join(["copskin", *argv]))
            continue
        console.print(f"[bold]{shlex.join(['copskin', *argv])}[/bold]")
        rc = subprocess.call(cmd)
        log.parent.mkdir(parents=True, exist_ok=True)
        with open(log, "a") as fh:
            fh.write(json.dumps({"run": str(run_dir), "argv": argv, "rc": rc}) + "\n")
        if rc != 0:
            console.print(f"[red]run {run_dir} failed (exit {rc})[/red]")
            return rc
    return 0
