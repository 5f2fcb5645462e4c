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

The command ``copskin emulate --port 5000 [--format whole|module] [--keys id|position]
[--source scripted|sim|replay FILE]`` is :mod:`copskin.cli.emulate`.
"""

from __future__ import annotations

import asyncio
import collections
import logging
import math
import threading
import time

from .protocol import encode_modules, encode_whole, welcome_frame
from .sources import FrameSource

__all__ = ["XelaEmulator", "FORMATS"]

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
