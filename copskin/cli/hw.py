"""``copskin hw check``: bring-up of a real hand's XELA server, read by a person at the robot.

``copskin hw check --xela ws://HOST:5000 [--out skin.yaml] [--seconds 3] [--no-press]``

1. connects (the client of :mod:`copskin.hardware.xela`: every frame validated, rejects explained);
2. records ``--seconds`` of the idle hand (nothing touching it; a taxel moving more than
   ``--rest-spread`` counts over the window is reported: the hand was not idle) and reports: stream rate
   ``(n − 1) / (t_last − t_first)`` over the arrival times; sequence behaviour (increments,
   repeats, gaps, drops); format and how sensors are keyed (whole hand, module ids, positions);
   model and hand side; per module the idle level (mean counts per axis), the noise (per-taxel
   standard deviation over the window, counts, and in mN at the nominal 700 counts/N), *dead*
   taxels (an axis pinned at 0 or 65535) and *stuck* taxels (no change on any axis over the
   window, ≥ 10 frames; real taxels always show some noise); the temperatures;
3. the **sign test** (unless ``--no-press``): asks for a firm press on any fingertip pad and
   watches for it (up to ``--press-timeout`` s). The pressed taxel is the one whose z counts
   move most, ``|Δz| ≥ max(200, 20 σ)`` for 3 consecutive frames. Counts rising under a press
   give the library's z sign −1 (a press is ``f_T,z < 0``: the taxel z axis is the outward
   normal and forces act on the link), falling +1. When the server sends ``calibrated``, its
   z sign under the same press gives ``server.calibrated_sign`` (library = sign · server).
   With ``--press-module NAME`` the person is asked to press that pad, and a press seen on
   another module is a problem: the stream map or the positional wiring is wrong;
4. ``--record FILE`` keeps the idle window as a recording (one row per frame: ``time`` Unix
   arrival, ``monotonic``, ``xela_seq``, ``xela_time``, raw ``counts``, ``temp``), for
   ``benchmarks/idle_contacts.py --recording`` and ``copskin emulate --source replay``;
5. writes (``--out``, atomically) the calibration file the client and ``copskin deploy`` read:
   offsets = the idle means (a tare), the measured z sign on every taxel, the nominal gains
   (``nominal: true`` until gains are measured), the temperature at the tare as ``ref_k``,
   ``server.sensor_keys`` when the server keys by position (edit it if the wiring differs),
   the dead and stuck taxels as ``masked`` (read as absent), and ``server.use_calibrated: false``.

The statistics, the press detection and the calibration file are those of
:mod:`copskin.hardware.check`, the printed report that of :mod:`copskin.cli._hw_report`.

Exit status: 0 all good; 1 the check ran but found problems (dead or stuck taxels, no press
seen, rejected frames); 2 a user error (:class:`copskin.errors.UsageError`, one line on
stderr): a bad argument, or no valid frame from the server (the line says what arrived and why
it was refused — a left hand, for one).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from copskin.cli._hw_report import print_press, print_report
from copskin.errors import UsageError, input_file, output_file, positive_float, user_input
from copskin.hardware.check import analyze_idle, calibration_from_check, detect_press
from copskin.hardware.recorder import Field, Recorder

__all__ = ["add_arguments", "run"]


def add_arguments(parser) -> None:
    sub = parser.add_subparsers(dest="action", metavar="ACTION", required=True)
    p = sub.add_parser("check", help="bring-up report of a XELA server; writes the calibration file")
    p.add_argument("--xela", required=True, help="ws://HOST:PORT of the XELA server")
    p.add_argument("--out", default=None, help="write the calibration YAML here (offsets, signs, wiring)")
    p.add_argument("--calibration", default=None, help="start from this calibration YAML (rotations, gains, wiring)")
    p.add_argument("--record", default=None, metavar="H5", help="keep the idle window as a recording (one row per frame)")
    p.add_argument("--seconds", type=positive_float, default=3.0, help="idle window (s), nothing touching the hand")
    p.add_argument("--rest-spread", type=positive_float, default=150.0,
                   help="a taxel moving more than this many counts in the idle window means it was not idle")
    p.add_argument("--no-press", action="store_true", help="skip the sign test")
    p.add_argument("--press-module", default=None, metavar="NAME",
                   help="ask for a press on this pad and check the stream reports it there (e.g. index_tip)")
    p.add_argument("--press-timeout", type=positive_float, default=20.0, help="how long to wait for the press (s)")
    p.add_argument("--wait", type=positive_float, default=10.0, help="how long to wait for the first valid frame (s)")


def _check_args(args):
    """The starting calibration; every argument checked before connecting (UsageError)."""
    import yaml

    from copskin.hardware.calibration import XelaCalibration

    if not args.xela.startswith(("ws://", "wss://")):
        raise UsageError(f"--xela {args.xela!r}: expected ws://HOST:PORT")
    from copskin.tactile.xela import module_names

    if args.press_module is not None and args.press_module not in module_names():
        raise UsageError(f"--press-module {args.press_module!r}: expected a module name from {list(module_names())}")
    if args.out:
        output_file(args.out, "--out")
    if args.record:
        if Path(args.record).is_file():
            raise UsageError(f"--record {args.record}: exists; recordings are not overwritten, choose a new name")
        output_file(args.record, "--record")
    if not args.calibration:
        return XelaCalibration.nominal_for()
    input_file(args.calibration, "--calibration")
    with user_input(f"--calibration {args.calibration}", (ValueError, yaml.YAMLError)):
        return XelaCalibration.load(args.calibration)


class _Collector:
    """``on_frame`` callback keeping every accepted frame while ``active``."""

    def __init__(self):
        self.frames, self.active = [], False

    def __call__(self, frame):
        if self.active:
            self.frames.append(frame)

    def take(self):
        out, self.frames = self.frames, []
        return out


def _collect(col: _Collector, seconds: float) -> list:
    col.take()
    col.active = True
    time.sleep(seconds)
    col.active = False
    return col.take()


def _record(path, frames, T: int) -> None:
    """The idle window as a recording of the one schema (:mod:`copskin.hardware.recorder`), one row per frame."""
    unix_minus_mono = time.time() - time.monotonic()
    fields = {"time": Field((), "f8", "s", "", "Unix time of the frame's arrival"),
              "monotonic": Field((), "f8", "s", "", "time.monotonic() of the frame's arrival"),
              "xela_seq": Field((), "i8", "", "", "server sequence number"),
              "xela_time": Field((), "f8", "s", "", "server Unix time of the frame"),
              "counts": Field((T, 3), "u2", "counts", "taxel", "raw counts, module order"),
              "temp": Field((T,), "f4", "K", "", "per-taxel temperature (0: not sent)")}
    with Recorder(path, fields, attrs={"source": "copskin hw check (idle window)"}) as rec:
        for f in frames:
            rec.append(time=f.arrival + unix_minus_mono, monotonic=f.arrival, xela_seq=f.seq, xela_time=f.time,
                       counts=f.counts, temp=np.zeros(T, np.float32) if f.temp is None else f.temp)


def run(args) -> int:
    from rich.console import Console

    from copskin.hardware.bringup import BringupError, first_frame
    from copskin.hardware.xela import XelaClient

    base = _check_args(args)
    console = Console()
    col = _Collector()
    with XelaClient(args.xela, calibration=base, tare_on_connect=False, use_server_calibration=False,
                    on_frame=col) as client:
        try:
            first = first_frame(client, args.wait)
        except BringupError as e:
            raise UsageError(f"--xela {args.xela}: {e}") from None
        console.print(f"connected to {args.xela}: recording {args.seconds:g} s of the idle hand — do not touch it")
        with console.status(f"recording the idle hand ({args.seconds:g} s)"):
            frames = _collect(col, args.seconds)
        if len(frames) < 2:
            raise UsageError(f"--xela {args.xela}: {len(frames)} frames in {args.seconds:g} s; {client.explain()}")
        if args.record:
            _record(args.record, frames, client.layout.num_taxels)
            console.print(f"recorded the idle window: {args.record} ({len(frames)} frames)")
        idle = analyze_idle([f.counts for f in frames], [f.arrival for f in frames], [f.seq for f in frames],
                            None if any(f.temp is None for f in frames) else [f.temp for f in frames])
        problems = print_report(console, args.xela, first, idle, client.stats(), client.layout, args.rest_spread)
        press = None
        if not args.no_press:
            pad = f"the {args.press_module} pad" if args.press_module else "one fingertip pad"
            console.print(f"[bold]sign test: press {pad} firmly now[/bold] (waiting up to {args.press_timeout:g} s)")
            col.take()
            col.active = True
            deadline = time.monotonic() + args.press_timeout
            while time.monotonic() < deadline and press is None:
                time.sleep(0.2)
                got = list(col.frames)
                if len(got) >= 3:
                    cal = None if any(f.calibrated is None for f in got) else [f.calibrated for f in got]
                    press = detect_press(idle, [f.counts for f in got], cal, client.layout)
            col.active = False
            problems += print_press(console, press, args.press_module)
    console.print("[green]all checks passed[/green]" if not problems else
                  f"[yellow]problems: {'; '.join(problems)}[/yellow]")
    if args.out:
        cal = calibration_from_check(idle, press, first.keys, base)
        cal.save(args.out)
        console.print(f"wrote {args.out} (offsets from the idle window, z sign "
                      f"{'measured' if press else 'nominal'}, gains nominal)")
    return 1 if problems else 0
