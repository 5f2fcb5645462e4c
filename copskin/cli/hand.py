"""``copskin hand``: the simulated Allegro hand with XELA pads; ``--render hand.png`` draws it.

The picture (:func:`copskin.sim.render.render_presses`): the hand held at a pose, the pads
coloured by module type (phalanx patches blue, palm green, curved tips orange; a pad that
reports contact turns red), and, for the pressed pose, one probe per pressed module with its
simulated CoP drawn as an arrow at the CoP point (length ∝ force, 3 cm per newton, pointing
into the pad along the force on it). Offscreen rendering needs a GL backend: ``MUJOCO_GL=egl``
(default here) or ``osmesa``; on Debian the packages ``libegl1`` / ``libosmesa6`` provide them.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from copskin.errors import UsageError, output_file, positive_int
from copskin.robot.allegro import build_model, pad_geom_names
from copskin.robot.hand_data import MODULE_ORDER, MODULE_PLACEMENTS
from copskin.sim.render import PRESS_TARGETS, gl_backend_error, render_presses

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--render", metavar="PNG", type=Path, default=None,
                        help="write an offscreen image of the hand to this PNG file")
    parser.add_argument("--no-press", action="store_true", help="draw the hand alone, without probes and CoP")
    parser.add_argument("--size", type=positive_int, nargs=2, default=(960, 720), metavar=("W", "H"),
                        help="image size in pixels (default 960 720)")
    parser.add_argument("--azimuth", type=float, default=205.0, help="camera azimuth (deg)")
    parser.add_argument("--elevation", type=float, default=-12.0, help="camera elevation (deg)")


def _summary(console) -> None:
    from rich.table import Table

    m = build_model(taxel_sites=False)
    t = Table(title=f"Allegro right hand + XELA: {m.nbody - 1} bodies, {m.njnt} joints, {m.nsensor} contact sensors")
    for col in ("module", "id", "link", "pad", "placement"):
        t.add_column(col)
    for name in MODULE_ORDER:
        pl = MODULE_PLACEMENTS[name]
        t.add_row(name, pl.module_id, pl.link, f"{pl.kind} ({len(pad_geom_names(name))} geom)", pl.source)
    console.print(t)


def run(args) -> int:
    os.environ.setdefault("MUJOCO_GL", "egl")
    from rich.console import Console

    if args.render is not None:
        output_file(args.render, "--render")
    console = Console()
    _summary(console)
    if args.render is None:
        return 0
    err = gl_backend_error()
    if err:
        raise UsageError(f"--render: cannot render, {err}; install libegl1 (MUJOCO_GL=egl) or "
                         "libosmesa6 (MUJOCO_GL=osmesa)")
    rows = render_presses(args.render, () if args.no_press else PRESS_TARGETS, tuple(args.size),
                          args.azimuth, args.elevation)
    for r in rows:
        console.print(f"{r['module']:>18}: applied {r['applied_N']:.2f} N, sim {r['sim_N']:.3f} N, "
                      f"error {r['force_err_pct']:.2f} %, point error {r['point_err_mm']:.3f} mm")
    console.print(f"wrote {args.render}")
    return 0
