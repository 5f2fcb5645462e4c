"""``copskin sensors``: describe the XELA modules of the hand; ``--plot DIR`` writes figures.

The table: every module of the right hand (name, XELA id, model, taxels, pitch), from
:func:`copskin.analysis.sensor_plots.module_table`. The figures ``modules.png``,
``hand_modules.png`` and ``cop.png`` are those of :mod:`copskin.analysis.sensor_plots`.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from copskin.analysis.sensor_plots import module_table, plot_cop_demo, plot_hand_modules, plot_modules
from copskin.errors import output_dir

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--plot", metavar="DIR", default=None,
                        help="write modules.png, hand_modules.png (and cop.png) into DIR")


def run(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.table import Table

    if args.plot:
        output_dir(args.plot, "--plot")

    table = Table(title="XELA uSkin modules, right Allegro hand (stream order: whole_hand_stream_order.csv)")
    for col, just in (("name", "left"), ("id", "right"), ("model", "left"), ("taxels", "right"),
                      ("pitch (mm)", "right")):
        table.add_column(col, justify=just)
    rows = module_table()
    for name, mid, model, n, pitch in rows:
        table.add_row(name, mid, model, str(n), f"{pitch:.3f}")
    table.add_row("total", "", "", str(sum(r[3] for r in rows)), "", style="bold")
    console = Console()
    console.print(table)
    if args.plot:
        out = Path(args.plot)
        written = [plot_modules(out / "modules.png"), plot_hand_modules(out / "hand_modules.png"),
                   plot_cop_demo(out / "cop.png")]
        for p in written:
            console.print(f"wrote {p}")
    return 0
