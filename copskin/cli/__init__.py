"""The ``copskin`` command: ``copskin <verb> ...``.

Each verb lives in its own module of this package, ``copskin/cli/<verb>.py`` (``demo``: the
tour, the package :mod:`copskin.cli.demo` with one module per stage), exposing
``add_arguments(parser)`` and ``run(args) -> int``: the arguments, the checks, the console
output and the error mapping, over library functions that take plain arguments. The module is
imported only when its verb runs, so ``copskin --help`` stays fast and a verb's heavy
dependencies (MuJoCo, rsl-rl) load only when needed.

Errors: a verb raises :class:`copskin.errors.UsageError` for a user's mistake (checked before
it starts work); :func:`main` prints it as one line, ``copskin VERB: error: <message>``, on
stderr and returns 2 — the same line and exit code argparse gives for a malformed command
line (:class:`copskin.errors.Parser`). Any other exception is a bug and keeps its traceback;
``--debug`` (before or after the verb) shows the traceback of a user error too.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from copskin.errors import Parser, UsageError

# verb -> (module, one-line help)
VERBS: dict[str, tuple[str, str]] = {
    "demo": ("copskin.cli.demo", "the project's tour: sensors, CoP round trips, figures"),
    "sensors": ("copskin.cli.sensors", "describe the XELA sensor modules; --plot DIR writes figures"),
    "hand": ("copskin.cli.hand", "the simulated Allegro hand with XELA pads; --render PNG draws it"),
    "train": ("copskin.cli.train", "train a touch-conditioned PPO policy (rsl-rl) on a task"),
    "eval": ("copskin.cli.eval", "the paper's evaluation protocol on trained runs: tables, CSV, JSON"),
    "export": ("copskin.cli.export", "export a policy to TorchScript and ONNX (+ sidecar), parity-checked"),
    "sweep": ("copskin.cli.sweep", "train representations x seeds, one independent command per run"),
    "plot": ("copskin.cli.plot", "training curves (mean reward vs env steps, mean +- std over seeds)"),
    "env": ("copskin.cli.env", "run a task (balance, insertion) for a few seconds; --video FILE films it"),
    "sysid": ("copskin.cli.sysid", "actuator identification: probe plans, simulated recordings, fit actuators.yaml"),
    "emulate": ("copskin.cli.emulate", "serve emulated XELA frames over WebSocket (loopback by default)"),
    "hw": ("copskin.cli.hw", "bring-up of a real hand: hw check --xela ws://HOST:5000 [--out skin.yaml]"),
    "deploy": ("copskin.cli.deploy", "run an exported policy on a hand (emulated or real) at the policy rate, safely"),
    "analyze": ("copskin.cli.analyze", "what a policy learned: probe (linear probe of the latent) | mass (clusters) | collect"),
    "viz": ("copskin.cli.viz", "live web viewer of the hand, taxels and CoP: --replay H5 | --source sim|emulator | --xela URL"),
    "calibrate": ("copskin.cli.calibrate", "taxel orientations from joint torques: collect | fit | apply | export | align | delay"),
}


def build_parser(verb: str | None = None) -> argparse.ArgumentParser:
    """The parser; only ``verb``'s module is imported (to add its arguments)."""
    parser = Parser(
        prog="copskin",
        description="Center-of-Pressure touch for sim-to-real dexterous manipulation.",
    )
    sub = parser.add_subparsers(dest="verb", metavar="VERB")
    for name, (module, help_text) in VERBS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        p.set_defaults(_module=module)
        if name == verb:
            importlib.import_module(module).add_arguments(p)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    verb = next((a for a in argv if not a.startswith("-")), None)
    parser = build_parser(verb)
    args = parser.parse_args(argv)
    if args.verb is None:
        parser.print_help()
        return 0
    mod = importlib.import_module(args._module)
    try:
        return int(mod.run(args) or 0)
    except UsageError as exc:
        if getattr(args, "debug", False):
            raise
        print(f"{args._prog}: error: {exc}", file=sys.stderr)
        return 2
