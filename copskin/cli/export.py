"""``copskin export RUN``: the trained policy as TorchScript and ONNX, checked, with its sidecar.

Written to ``<run>/export/`` (or ``--out``) by :func:`copskin.rl.export.export_run`: the files
``policy.pt``, ``policy.onnx``, ``policy.yaml`` (the sidecar ``deploy`` requires) and
``parity.json`` (actions and hidden states of both exports against the in-process policy on a
recorded rollout, within 1e-5, or nothing is moved into place); the module docstring of
:mod:`copskin.rl.export` describes each.
"""

from __future__ import annotations

from pathlib import Path

from copskin.errors import output_dir, positive_int
from copskin.rl.config import check_run_dirs
from copskin.rl.export import export_run

__all__ = ["add_arguments", "run"]


def add_arguments(p) -> None:
    p.add_argument("run", metavar="RUN", help="a run directory")
    p.add_argument("--checkpoint", default=None, help="checkpoint file (default: the newest)")
    p.add_argument("--out", default=None, help="output directory (default RUN/export)")
    p.add_argument("--steps", type=positive_int, default=60, help="recorded steps for the parity check")


def run(args) -> int:
    from rich.console import Console

    check_run_dirs([args.run], checkpoint=args.checkpoint)
    output_dir(args.out if args.out is not None else Path(args.run) / "export", "--out")
    res = export_run(args.run, out=args.out, checkpoint=args.checkpoint, steps=args.steps)
    c = Console()
    p = res["parity"]
    c.print(f"exported {', '.join(res['files'])} to {res['dir']}")
    c.print(f"parity over {p['steps']} steps: actions jit {p['jit_actions']:.2e} onnx {p['onnx_actions']:.2e}; "
            f"hidden jit {p['jit_hidden']:.2e} onnx {p['onnx_hidden']:.2e} (tol {p['tol']:g})")
    return 0
