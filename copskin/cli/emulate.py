"""``copskin emulate``: serve emulated XELA frames over WebSocket (loopback by default).

    copskin emulate --port 5000 [--format whole|module] [--keys id|position]
                    [--source scripted|sim|idle|replay FILE] [--world real.yaml]

The server is :class:`copskin.hardware.emulator.XelaEmulator`; the frames come from
scripted CoP-model presses, the MuJoCo hand with a probe, an idle skin or a recording
(:mod:`copskin.hardware.sources`), through a randomized, nominal or emulated world's skin.
"""

from __future__ import annotations

import asyncio
import logging
import math

from copskin.errors import UsageError, input_file, nonnegative_float, output_file, port, positive_float, user_input
from copskin.hardware.calibration import XelaCalibration
from copskin.hardware.emulator import FORMATS, XelaEmulator
from copskin.hardware.sim import SimForces, probe_scene
from copskin.hardware.sources import ReplaySource, ResponseSource, ScriptedPresses, StaticForces, TaxelResponse
from copskin.hardware.world_config import WorldConfig
from copskin.hardware.world_skin import world_response
from copskin.tactile.xela import allegro_right

__all__ = ["add_arguments", "run"]

log = logging.getLogger(__name__)


def add_arguments(parser) -> None:
    parser.add_argument("--host", default="127.0.0.1", help="interface to bind (default: loopback only)")
    parser.add_argument("--port", type=port, default=5000, help="TCP port (default 5000; 0: any free port)")
    parser.add_argument("--format", choices=FORMATS, default="whole", help="whole-hand or per-module frames")
    parser.add_argument("--keys", choices=("id", "position"), default="id",
                        help="per-module sensor keys: module ids ('13') or positions ('1', '2', ... as real servers)")
    parser.add_argument("--handedness", choices=("right", "left"), default="right",
                        help="whole-hand model name XR23AHRCPP (right) or XR23AHLCPP (left)")
    parser.add_argument("--constant-seq", action="store_true",
                        help="never increment 'message' (as the vendor's simulator); the server time still advances")
    parser.add_argument("--source", nargs="+", default=["scripted"], metavar="KIND",
                        help="'scripted' (CoP-model presses on the fingertips), 'sim' (MuJoCo hand, a probe "
                             "pressing --press-module with 1 ± 0.5 N), 'idle' (nothing touches the skin) or "
                             "'replay FILE' (a recording)")
    parser.add_argument("--world", default=None, metavar="YAML",
                        help="serve the skin of an emulated world (real.yaml, docs/world.md) instead of "
                             "--seed/--noise/--nominal-skin")
    parser.add_argument("--press-module", default="index_tip", help="the pad the 'sim' probe presses")
    parser.add_argument("--rate", type=positive_float, default=None, help="frames per second (default 100, or the recording's)")
    parser.add_argument("--duration", type=positive_float, default=None, help="stop after this many seconds")
    parser.add_argument("--seed", type=int, default=0, help="seed of the skin's random parameters and noise")
    parser.add_argument("--noise", type=nonnegative_float, default=3.5, help="per-axis noise, counts (default 3.5 ≈ 5 mN)")
    parser.add_argument("--nominal-skin", action="store_true",
                        help="skin with exactly the nominal offset, gain and rotations (else randomized)")
    parser.add_argument("--calibration-out", default=None, metavar="YAML",
                        help="write the emulated skin's true calibration (for the client) to this file")


def _check_args(args) -> None:
    """Every argument, before a source is built or a file written (a :class:`~copskin.errors.UsageError`)."""
    kind = args.source[0]
    if kind == "replay":
        if len(args.source) != 2:
            raise UsageError("--source replay FILE: expected exactly one recording file")
        input_file(args.source[1], "--source replay")
        if args.calibration_out:
            raise UsageError("--calibration-out: only for the scripted and sim sources (a replay has no skin model)")
    elif kind not in ("scripted", "sim", "idle") or len(args.source) != 1:
        raise UsageError(f"--source {' '.join(args.source)!r}: expected 'scripted', 'sim', 'idle' or 'replay FILE'")
    if getattr(args, "world", None):
        input_file(args.world, "--world")
    if kind == "sim" and args.press_module not in allegro_right():
        raise UsageError(f"--press-module {args.press_module!r}: expected a module name from "
                         f"{list(allegro_right())}")
    if args.calibration_out:
        output_file(args.calibration_out, "--calibration-out")


def _source_from_args(args):
    _check_args(args)
    kind = args.source[0]
    if kind == "replay":
        flag = f"--source replay {args.source[1]}"
        with user_input(flag, (ValueError, OSError), fields={"path": flag}):
            return ReplaySource(args.source[1]), None
    if getattr(args, "world", None):
        import yaml

        with user_input(f"--world {args.world}", (ValueError, TypeError, yaml.YAMLError)):
            response = world_response(WorldConfig.load(args.world))
    elif args.nominal_skin:
        response = TaxelResponse(XelaCalibration.nominal_for(), noise=args.noise, seed=args.seed)
    else:
        response = TaxelResponse.randomized(seed=args.seed, noise=args.noise)
    rate = args.rate or 100.0
    if kind == "idle":
        return ResponseSource(StaticForces(), response, rate=rate), response.truth
    if kind == "sim":
        sim = probe_scene(args.press_module, force=lambda t: 1.0 + 0.5 * math.sin(math.pi * t))
        return ResponseSource(SimForces(sim), response, rate=rate), response.truth
    return ResponseSource(ScriptedPresses(rate=rate), response, rate=rate), response.truth


def run(args) -> int:
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    source, truth = _source_from_args(args)
    if args.calibration_out:
        truth.save(args.calibration_out)
        print(f"wrote the emulated skin's calibration to {args.calibration_out}")
    emu = XelaEmulator(source, host=args.host, port=args.port, format=args.format, rate=args.rate,
                       hold_until_client=truth is None, keys=args.keys, handedness=args.handedness,
                       seq_increments=not args.constant_seq)
    if args.host not in ("127.0.0.1", "localhost", "::1"):
        log.warning("xela emulator: binding %s, reachable beyond this machine", args.host)
    try:
        asyncio.run(emu.serve(args.duration))
    except KeyboardInterrupt:
        pass
    print(f"sent {emu.sent} frames, skipped {emu.skipped} late ticks")
    return 0
