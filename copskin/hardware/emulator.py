"""A real WebSocket server that speaks the XELA server protocol (hardware.md §3).

:class:`XelaEmulator` serves frames from a :class:`~copskin.hardware.sources.FrameSource` at a
fixed rate to every connected client, in the whole-hand or the per-module format; each new
client first receives the welcome frame. It binds to loopback (``127.0.0.1``) unless told
otherwise. Test hooks: :meth:`~XelaEmulator.pause` / :meth:`~XelaEmulator.resume` (a stalled
stream with the connection kept open) and :meth:`~XelaEmulator.inject` (raw messages, for
malformed frames and sequence regressions).

The sequence number ``message`` starts at ``seq_start`` (0) with every server start, as a
restarted real server does. Ticks follow an absolute schedule ``t0 + k / rate``; a tick that
is late by more than one period is skipped (counted in ``skipped``), never bunched.

CLI: ``copskin emulate --port 5000 [--format whole|module] [--keys id|position]
[--source scripted|sim|replay FILE]``.
"""

from __future__ import annotations

import asyncio
import collections
import logging
import math
import threading
import time

from copskin.errors import UsageError, input_file, nonnegative_float, output_file, port, positive_float, user_input
from copskin.tactile.xela import allegro_right

from .calibration import XelaCalibration
from .protocol import encode_modules, encode_whole, welcome_frame
from .sim import SimForces, probe_scene
from .sources import FrameSource, ReplaySource, ResponseSource, ScriptedPresses, StaticForces, TaxelResponse
from .world_config import WorldConfig
from .world_skin import world_response

__all__ = ["XelaEmulator", "add_arguments", "run"]

log = logging.getLogger(__name__)
FORMATS = ("whole", "module")


class XelaEmulator:
    """WebSocket server of emulated XELA frames.

    Args:
        source: what the skin reports each tick.
        host: interface to bind (default loopback only).
        port: TCP port; 0 picks a free one (read :attr:`port` after start).
        format: ``"whole"`` (one 368-taxel sensor object) or ``"module"`` (one per module).
        rate: frames per second (default: the source's ``rate``, else 100).
        handedness: ``"right"`` or ``"left"`` (whole-hand model name).
        keys: per-module format only: ``"id"`` (sensor objects keyed by module id, ``"13"``) or
            ``"position"`` (``"1"``, ``"2"``, … in the layout's positional order, as real
            per-module servers do).
        seq_start: the first sequence number.
        seq_increments: False sends the same ``message`` every frame (as the vendor's simulator
            does); the server ``time`` still advances.
        hold_until_client: while no client is connected, do not advance the source (a replay
            then starts at its first frame for the first client).
        manual: no producer: frames go out only when :meth:`push` sends them (a stepped,
            simulated-time world such as :class:`copskin.hardware.world.EmulatedWorld` decides
            when; ``rate`` is then only what the server claims).
    """

    def __init__(self, source: FrameSource, *, host: str = "127.0.0.1", port: int = 5000,
                 format: str = "whole", rate: float | None = None, handedness: str = "right",
                 seq_start: int = 0, hold_until_client: bool = False, keys: str = "id",
                 seq_increments: bool = True, manual: bool = False):
        if not isinstance(source, FrameSource):
            raise ValueError(f"source: expected a FrameSource, got {type(source).__name__}")
        if format not in FORMATS:
            raise ValueError(f"format: expected one of {FORMATS}, got {format!r}")
        rate = rate if rate is not None else (source.rate or 100.0)
        if not (rate > 0 and math.isfinite(rate)):
            raise ValueError(f"rate: expected a positive finite rate in Hz, got {rate}")
        if keys not in ("id", "position"):
            raise ValueError(f"keys: expected 'id' or 'position', got {keys!r}")
        if handedness not in ("right", "left"):
            raise ValueError(f"handedness: expected 'right' or 'left', got {handedness!r}")
        if not (isinstance(port, int) and 0 <= port < 65536):
            raise ValueError(f"port: expected an integer in [0, 65535], got {port!r}")
        self.source, self.host, self.format, self.rate = source, host, format, float(rate)
        self.handedness, self.seq_start = handedness, int(seq_start)
        self.hold_until_client = bool(hold_until_client)
        self.keys, self.seq_increments = keys, bool(seq_increments)
        self.manual = bool(manual)
        self.layout = source.layout
        self._port = port
        self.sent = self.skipped = self.index = 0
        self.seq = self.seq_start
        self._clients: set = set()
        self._inject: collections.deque = collections.deque()
        self._paused = False
        self._server = None
        self._producer: asyncio.Task | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._stop_event: asyncio.Event | None = None
        self.finished = False

    @property
    def port(self) -> int:
        return self._port

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self._port}"

    @property
    def clients(self) -> int:
        return len(self._clients)

    def pause(self) -> None:
        """Stop sending data frames; connections stay open."""
        self._paused = True

    def resume(self) -> None:
        self._paused = False

    def inject(self, *messages) -> None:
        """Send raw messages (``str`` or ``bytes``) to every client before the next tick
        (thread-safe, order kept)."""
        self._inject.extend(messages)

    # asyncio API --------------------------------------------------------------------------
    async def start(self) -> None:
        from websockets.asyncio.server import serve

        self._stop_event = asyncio.Event()
        self._server = await serve(self._handler, self.host, self._port, compression=None,
                                   ping_interval=None, max_size=None, close_timeout=1.0)
        self._port = self._server.sockets[0].getsockname()[1]
        self._loop = asyncio.get_running_loop()
        if not self.manual:
            self._producer = asyncio.create_task(self._produce())
        log.info("xela emulator: %s, %s format, %.1f Hz", self.url, self.format, self.rate)

    async def stop(self) -> None:
        if self._producer is not None:
            self._producer.cancel()
            try:
                await self._producer
            except (asyncio.CancelledError, Exception):
                pass
        if self._server is not None:
            self._server.close()
            await self._server.wait_closed()
        self._clients.clear()

    async def serve(self, duration: float | None = None) -> None:
        """Start, serve for ``duration`` seconds (forever if None) or until the source ends."""
        await self.start()
        try:
            if duration is None:
                await self._producer
            else:
                await asyncio.wait({self._producer}, timeout=duration)
        finally:
            await self.stop()

    async def _handler(self, ws) -> None:
        try:
            await ws.send(welcome_frame())
            self._clients.add(ws)
            await ws.wait_closed()
        finally:
            self._clients.discard(ws)

    def _encode(self, counts, calibrated, t: float, temp=None) -> str:
        if self.format == "whole":
            if temp is None:
                return encode_whole(self.seq, t, counts, self.layout, calibrated, self.handedness)
            return encode_whole(self.seq, t, counts, self.layout, calibrated, self.handedness, temp_k=temp)
        return encode_modules(self.seq, t, counts, self.layout, calibrated, keys=self.keys)

    def push(self, counts, calibrated=None, t: float | None = None, temp=None) -> None:
        """Manual mode: encode one frame (server time ``t``, default now; per-taxel ``temp`` K in
        module order, whole-hand format) and send it to every client, from any thread; frames
        keep their order. Needs :meth:`start_background`."""
        if not self.manual:
            raise RuntimeError("XelaEmulator.push: only in manual mode (XelaEmulator(..., manual=True))")
        if self._loop is None or self._loop.is_closed():
            raise RuntimeError("XelaEmulator.push: the server is not running (start_background first)")
        text = self._encode(counts, calibrated, time.time() if t is None else float(t), temp)
        self.seq += int(self.seq_increments)
        self.index += 1

        def send():
            from websockets.asyncio.server import broadcast

            if self._clients:
                broadcast(list(self._clients), text)
                self.sent += 1

        self._loop.call_soon_threadsafe(send)

    async def _produce(self) -> None:
        from websockets.asyncio.server import broadcast

        loop = asyncio.get_running_loop()
        period = 1.0 / self.rate
        t0, k = loop.time(), 0
        while True:
            while self._inject:
                broadcast(list(self._clients), self._inject.popleft())
            if not self._paused and (self._clients or not self.hold_until_client):
                try:
                    counts, cal = self.source.frame(self.index, time.time())
                except StopIteration:
                    self.finished = True
                    return
                self.index += 1
                if self._clients:
                    broadcast(list(self._clients), self._encode(counts, cal, time.time()))
                    self.sent += 1
                self.seq += int(self.seq_increments)
            k += 1
            late = loop.time() - (t0 + k * period)
            if late > period:
                n = int(late / period)
                self.skipped += n
                k += n
            await asyncio.sleep(max(0.0, t0 + k * period - loop.time()))

    # background thread --------------------------------------------------------------------
    def start_background(self) -> "XelaEmulator":
        """Serve from a daemon thread with its own event loop; returns once listening."""
        if self._thread is not None:
            raise RuntimeError("XelaEmulator.start_background: already running")
        ready, err = threading.Event(), []

        def main():
            loop = asyncio.new_event_loop()
            self._loop = loop
            try:
                loop.run_until_complete(self.start())
            except BaseException as e:  # report bind errors to the caller
                err.append(e)
                ready.set()
                loop.close()
                return
            ready.set()
            try:
                loop.run_until_complete(self._stop_event.wait())
                loop.run_until_complete(self.stop())
            finally:
                loop.close()

        self._thread = threading.Thread(target=main, name="xela-emulator", daemon=True)
        self._thread.start()
        ready.wait()
        if err:
            self._thread = None
            raise err[0]
        return self

    def stop_background(self, timeout: float = 5.0) -> None:
        if self._thread is None:
            return
        if self._loop is not None and not self._loop.is_closed():
            self._loop.call_soon_threadsafe(self._stop_event.set)
        self._thread.join(timeout)
        self._thread = None

    def __enter__(self) -> "XelaEmulator":
        return self.start_background()

    def __exit__(self, *exc) -> None:
        self.stop_background()


# --- CLI ---------------------------------------------------------------------------------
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
