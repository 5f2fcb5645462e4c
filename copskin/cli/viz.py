"""``copskin viz``: the live web viewer of the hand, its taxels and CoP (``docs/viz.md``).

One of three sources:

* ``--replay FILE`` — any recording of the one schema (deploy logs, ``hw check --record``,
  calibration and sysid recordings), with a time slider, pause and speed on the page;
  ``--calibration`` decodes raw counts, ``--tare-rows N`` tares them over the first N rows;
* ``--source sim`` — the emulator's MuJoCo hand with a probe pressing ``--press-module``,
  read directly; ``--source emulator`` — the same simulation served by an in-process XELA
  emulator and read back through the real client (protocol, decoder and counters included);
* ``--xela ws://HOST:PORT`` — a live XELA server (``--calibration FILE``; tared at rest on
  connect unless ``--no-tare``).

The page is served on ``--host``/``--port`` (loopback, 8080 by default; a busy port is
replaced by the next free one, the URL is printed). ``--seconds N`` stops after N seconds
(tests, CI); ``--screenshot PNG`` (with ``--seconds``) saves what a headless Chromium shows at
the end.
"""

from __future__ import annotations

import argparse
import math
import time

from copskin.errors import (UsageError, input_file, nonnegative_float, nonnegative_int, output_file, port,
                            positive_float, user_input)
from copskin.viz.browser import find_chromium, screenshot
from copskin.viz.markers import MarkerStyle
from copskin.viz.sources import ClientSource, ReplaySource, SimSource, load_replay

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    src = parser.add_mutually_exclusive_group(required=True)
    src.add_argument("--replay", metavar="H5", default=None, help="play back a recording (docs/recording.md)")
    src.add_argument("--source", choices=("sim", "emulator"), default=None,
                     help="the simulated hand: read directly (sim) or through an emulated XELA server (emulator)")
    src.add_argument("--xela", default=None, metavar="URL", help="ws://HOST:PORT of a live XELA server")
    parser.add_argument("--calibration", default=None, metavar="YAML",
                        help="XELA calibration (counts -> N, rotations) for --xela and for a replay of raw counts")
    parser.add_argument("--no-tare", action="store_true", help="--xela: keep the calibration's offsets (no tare)")
    parser.add_argument("--tare-rows", type=nonnegative_int, default=0,
                        help="--replay of raw counts: tare over the first N rows (default 0: the calibration's "
                             "offsets)")
    parser.add_argument("--speed", type=positive_float, default=1.0, help="--replay: playback speed (x real time)")
    parser.add_argument("--no-loop", action="store_true", help="--replay: stop on the last row instead of looping")
    parser.add_argument("--start", type=nonnegative_float, default=0.0,
                        help="--replay: start at this time (s from the first row)")
    parser.add_argument("--pause", action="store_true", help="--replay: start paused")
    parser.add_argument("--press-module", default="index_tip", help="--source: the pad the probe presses")
    parser.add_argument("--host", default="127.0.0.1", help="interface to serve the page on (default loopback)")
    parser.add_argument("--port", type=port, default=8080, help="TCP port of the page (default 8080; 0: any free)")
    parser.add_argument("--fps", type=positive_float, default=20.0, help="page updates per second (default 20)")
    parser.add_argument("--seconds", type=positive_float, default=None, help="stop after this many seconds")
    parser.add_argument("--trace", nargs="+", default=None, metavar="MODULE",
                        help="modules with a force trace (default the four fingertips; 'all': every module)")
    parser.add_argument("--trace-seconds", type=positive_float, default=5.0, help="length of the force traces (s)")
    parser.add_argument("--force-max", type=positive_float, default=0.5,
                        help="taxel force (N) drawn at full colour and size (default 0.5)")
    parser.add_argument("--look-at", default=None, metavar="MODULE",
                        help="start the view facing this module's pad (e.g. index_tip) instead of the whole hand")
    parser.add_argument("--screenshot", default=None, metavar="PNG",
                        help="with --seconds: save a headless-Chromium screenshot of the page at the end")


def _check_args(args):
    """Every argument checked before a server, client or file is opened; returns the
    calibration (or None)."""
    import yaml

    from copskin.tactile.xela import module_names

    if args.xela is not None and not args.xela.startswith(("ws://", "wss://")):
        raise UsageError(f"--xela {args.xela!r}: expected ws://HOST:PORT")
    if args.replay is not None:
        input_file(args.replay, "--replay")
    if args.source is not None and args.press_module not in module_names():
        raise UsageError(f"--press-module {args.press_module!r}: expected a module name from {list(module_names())}")
    if args.look_at is not None and args.look_at not in module_names():
        raise UsageError(f"--look-at {args.look_at!r}: expected a module name from {list(module_names())}")
    if args.calibration is not None and args.source is not None:
        raise UsageError("--calibration: not with --source (the emulated skin brings its own)")
    for flag, given in (("--tare-rows", args.tare_rows), ("--start", args.start), ("--pause", args.pause),
                        ("--no-loop", args.no_loop), ("--speed", args.speed != 1.0)):
        if given and args.replay is None:
            raise UsageError(f"{flag}: only with --replay")
    if args.trace is not None:
        if args.trace == ["all"]:
            args.trace = list(module_names())
        bad = [m for m in args.trace if m not in module_names()]
        if bad:
            raise UsageError(f"--trace {' '.join(bad)}: expected module names from {list(module_names())} or 'all'")
    if args.screenshot is not None:
        if args.seconds is None:
            raise UsageError("--screenshot: needs --seconds (the screenshot is taken at the end)")
        output_file(args.screenshot, "--screenshot")
        if find_chromium() is None:
            raise UsageError("--screenshot: no Chromium found (install Debian's 'chromium' or set COPSKIN_CHROMIUM)")
    try:
        import viser  # noqa: F401
    except ImportError:
        raise UsageError("viz: needs the 'viz' extra (pip install 'copskin[viz]': viser)") from None
    calibration = None
    if args.calibration is not None:
        from copskin.hardware.calibration import XelaCalibration

        input_file(args.calibration, "--calibration")
        with user_input(f"--calibration {args.calibration}", (ValueError, KeyError, TypeError, yaml.YAMLError)):
            calibration = XelaCalibration.load(args.calibration)
    return calibration


def _make_source(args, calibration, closers: list):
    """``(ViewSource, model or None, first joint angles or None)`` for the arguments; what must
    be stopped goes in ``closers``."""
    if args.replay is not None:
        flag = f"--replay {args.replay}"
        with user_input(flag, (ValueError, OSError, KeyError), fields={"path": flag, "tare_rows": "--tare-rows"}):
            data = load_replay(args.replay, calibration, args.tare_rows)
        src = ReplaySource(data, speed=args.speed, loop=not args.no_loop)
        if args.start > src.timeline.duration:
            raise UsageError(f"--start {args.start:g}: the recording lasts {src.timeline.duration:.2f} s")
        src.timeline.seek(args.start, src.clock())
        if args.pause:
            src.timeline.pause(src.clock())
        i = src.timeline.index_at(args.start)
        return src, None, None if data.q is None else data.q[i]
    from copskin.hardware.xela import XelaClient

    if args.xela is not None:
        client = XelaClient(args.xela, calibration=calibration, tare_on_connect=not args.no_tare).start()
        closers.append(client.stop)
        return ClientSource(client), None, None
    from copskin.hardware.sim import probe_scene

    sim = probe_scene(args.press_module, force=lambda t: 0.6 * (1.0 - math.cos(math.pi * t)))
    if args.source == "sim":
        return SimSource(sim), sim.model, sim.joints()[0]
    from copskin.hardware.calibration import XelaCalibration
    from copskin.hardware.emulator import XelaEmulator
    from copskin.hardware.sim import SimForces
    from copskin.hardware.sources import ResponseSource, TaxelResponse

    truth = XelaCalibration.nominal_for()
    emu = XelaEmulator(ResponseSource(SimForces(sim), TaxelResponse(truth, noise=3.5)), port=0,
                       rate=100.0).start_background()
    closers.append(emu.stop_background)
    client = XelaClient(emu.url, calibration=truth, tare_on_connect=False).start()
    closers.insert(0, client.stop)
    return ClientSource(client, joints=lambda: sim.joints()[0], label=f"emulator {emu.url}"), sim.model, sim.joints()[0]


def run(args: argparse.Namespace) -> int:
    from rich.console import Console

    from copskin.viz.server import FINGERTIPS, Viewer

    calibration = _check_args(args)
    console = Console()
    closers: list = []
    viewer = None
    try:
        source, model, q0 = _make_source(args, calibration, closers)
        camera = None
        if args.look_at is not None:
            from copskin.viz.kinematics import HandKinematics, camera_facing

            kin = HandKinematics(model)
            camera = camera_facing(kin.pose(q0), kin.modules, args.look_at, distance=0.12)
        viewer = Viewer(source, host=args.host, port=args.port, fps=args.fps, trace_seconds=args.trace_seconds,
                        trace_modules=tuple(args.trace or FINGERTIPS), model=model,
                        style=MarkerStyle(force_max=args.force_max), camera=camera)
        if viewer.port != args.port and args.port != 0:
            console.print(f"[yellow]port {args.port} is busy; serving on {viewer.port}[/yellow]")
        viewer.start()
        console.print(f"viewer of {source.label}: open {viewer.url}" + ("" if args.seconds else " (Ctrl-C stops)"))
        start = time.monotonic()
        try:
            if args.screenshot:
                screenshot(viewer.url, args.screenshot, wait=args.seconds)
                console.print(f"wrote {args.screenshot}")
            while args.seconds is None or time.monotonic() - start < args.seconds:
                time.sleep(0.1)
        except KeyboardInterrupt:
            pass
    finally:
        if viewer is not None:
            viewer.stop()
        for close in closers:
            close()
    console.print(f"{viewer.frames} page updates in {time.monotonic() - start:.1f} s, {viewer.errors} errors")
    return 0
