"""``copskin hw check``: bring-up of a real hand's XELA server, read by a person at the robot.

``copskin hw check --xela ws://HOST:5000 [--out skin.yaml] [--seconds 3] [--no-press]``

1. connects (the client of :mod:`.xela`: every frame validated, rejects explained);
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

Exit status: 0 all good; 1 the check ran but found problems (dead or stuck taxels, no press
seen, rejected frames); 2 a user error (:class:`copskin.errors.UsageError`, one line on
stderr): a bad argument, or no valid frame from the server (the line says what arrived and why
it was refused — a left hand, for one).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from copskin.errors import UsageError, input_file, output_file, positive_float, user_input

from .check_report import print_press, print_report
from .recorder import Field, Recorder

__all__ = ["IdleReport", "analyze_idle", "detect_press", "PressResult", "calibration_from_check",
           "add_arguments", "run"]

log = logging.getLogger(__name__)


@dataclass
class IdleReport:
    """Statistics of an idle window of ``F`` frames, module order: ``mean``, ``std`` ``(T, 3)``
    counts; ``dead``, ``stuck`` ``(T,)`` bool; ``temp`` ``(T,)`` K mean or None; ``rate_hz``;
    ``frames``; ``seq_steps`` the multiset of sequence differences as ``{step: count}``;
    ``spread (T, 3)`` max − min counts over the window (the at-rest test of :mod:`.tare`)."""

    mean: np.ndarray
    std: np.ndarray
    dead: np.ndarray
    stuck: np.ndarray
    temp: np.ndarray | None
    rate_hz: float
    frames: int
    seq_steps: dict = field(default_factory=dict)
    spread: np.ndarray | None = None


def analyze_idle(counts, arrivals, seqs, temps=None) -> IdleReport:
    """``counts (F, T, 3)``, ``arrivals (F,)`` monotonic s, ``seqs (F,)``, ``temps (F, T)`` or None."""
    c = np.asarray(counts, dtype=np.float64)
    if c.ndim != 3 or c.shape[-1] != 3 or len(c) < 2:
        raise ValueError(f"counts: expected (F >= 2, T, 3), got {c.shape}")
    a = np.asarray(arrivals, dtype=np.float64)
    rate = (len(a) - 1) / (a[-1] - a[0]) if a[-1] > a[0] else 0.0
    dead = np.any(np.all((c == 0) | (c == 65535), axis=0), axis=-1)
    stuck = np.all(np.ptp(c, axis=0) == 0, axis=-1) & (len(c) >= 10) & ~dead
    steps, n = np.unique(np.diff(np.asarray(seqs, dtype=np.int64)), return_counts=True)
    temp = None if temps is None else np.asarray(temps, dtype=np.float64).mean(0)
    return IdleReport(c.mean(0), c.std(0), dead, stuck, temp, float(rate), len(c),
                      {int(k): int(v) for k, v in zip(steps, n)}, np.ptp(c, axis=0))


@dataclass
class PressResult:
    """The sign test: the pressed ``row`` (module order) and its ``module``; ``dz`` counts
    (mean z change over the detecting frames); ``sign_z`` the library's z sign; ``server_sign_z``
    from ``calibrated`` (or None)."""

    row: int
    module: str
    dz: float
    sign_z: int
    server_sign_z: int | None


def detect_press(idle: IdleReport, frames, calibrated=None, layout=None, min_counts: float = 200.0,
                 sigmas: float = 20.0, consecutive: int = 3) -> PressResult | None:
    """The first press in ``frames (F, T, 3)`` counts (module docstring); ``calibrated (F, T, 3)``
    the server's values of the same frames or None. None when no press is seen."""
    from .protocol import Layout
    from .tare import describe_row

    layout = Layout.allegro_right() if layout is None else layout
    c = np.asarray(frames, dtype=np.float64)
    thr = np.maximum(min_counts, sigmas * idle.std[:, 2])
    dz = c[:, :, 2] - idle.mean[:, 2]
    hit = np.abs(dz) >= thr
    ok = ~(idle.dead | idle.stuck)
    run = 0
    for k in range(len(c)):
        if np.any(hit[k] & ok):
            run += 1
            if run >= consecutive:
                ks = slice(k - consecutive + 1, k + 1)
                score = np.where(ok, np.abs(dz[ks]).mean(0), 0.0)
                row = int(np.argmax(score))
                d = float(dz[ks, row].mean())
                server = None
                if calibrated is not None and calibrated[k] is not None:
                    sz = float(np.mean([calibrated[j][row, 2] for j in range(ks.start, ks.stop)]))
                    # library = sign · server, and the library's f_T,z under a press is < 0
                    server = int(np.sign(-sz)) if sz != 0 else None
                return PressResult(row, describe_row(layout, row).split("/")[0], d, -1 if d > 0 else 1, server)
        else:
            run = 0
    return None


def calibration_from_check(idle: IdleReport, press: PressResult | None, keys: str, base=None):
    """The calibration file's content (an :class:`~.calibration.XelaCalibration`) from a check."""
    from .calibration import XelaCalibration
    from .protocol import Layout

    base = XelaCalibration.nominal_for() if base is None else base
    if keys == "position" and not base.layout.explicit_keys:
        layout = Layout.allegro_right(sensor_keys=dict(base.layout.position_keys))
        base = replace(base, layout=layout)
    sign = base.sign.copy()
    server_sign = base.server_sign.copy()
    if press is not None:
        sign[:, 2] = press.sign_z
        if press.server_sign_z is not None:
            server_sign[2] = press.server_sign_z
    return replace(base, offset=idle.mean.copy(), sign=sign, temp_ref=idle.temp, server_sign=server_sign,
                   use_server=False, nominal=True, masked=base.masked | idle.dead | idle.stuck)


# --- command line ----------------------------------------------------------------------------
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

    from .calibration import XelaCalibration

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
    """The idle window as a recording of the one schema (:mod:`.recorder`), one row per frame."""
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

    from .bringup import BringupError, first_frame
    from .xela import XelaClient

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
