"""Asynchronous WebSocket client for the XELA server, with a synchronous ``latest()``.

Pipeline per message (all in the client's background event loop):

1. :func:`~copskin.hardware.protocol.parse_frame` validates it (rejects are counted by
   reason, the welcome frame is skipped) and reorders the stream into module order through
   the explicit index map;
2. frames whose ``message`` sequence does not increase are dropped (``regressions``); gaps are
   counted as ``missed`` (the counter restarts on every connection: a restarted server
   counts from its own start);
3. counts → taxel-frame newtons ``sign · (counts − offset) / gain`` (or the server's
   ``calibrated`` field when present and ``use_server_calibration``), then sensor frame
   ``f_S = R_i f_T`` with the calibrated rotations (:class:`~.calibration.XelaCalibration`);
4. the :class:`XelaFrame` becomes ``latest()``: one attribute assignment, so a control loop
   in another thread reads a complete frame without locks.

Tare: the offset is replaced by the mean of the counts of ``tare_frames`` consecutive
accepted frames: on the first connection (``tare_on_connect``; on every reconnection too only
with ``retare_on_reconnect``, since the hand may be in contact by then) and on
:meth:`XelaClient.tare`.
Staleness: :meth:`XelaClient.is_stale` is true when the newest frame arrived more than
``stale_after`` seconds ago (monotonic clock, evaluated at call time, so a control loop that
calls it each period sees a stall within one period of ``stale_after``); the background loop
also logs one warning per stale episode. Reconnection: after any failure or close the client
waits ``backoff_initial · 2^k`` seconds, capped at ``backoff_max``; ``k`` resets once a
connection delivers a valid frame.
"""

from __future__ import annotations

import asyncio
import collections
import concurrent.futures
import logging
import threading
import time
from dataclasses import dataclass

import numpy as np

from .calibration import XelaCalibration
from .decoder import XelaDecoder, XelaFrame
from .protocol import DEFAULT_MAX_BYTES, REJECT_REASONS, FrameError, RawFrame, parse_frame

__all__ = ["XelaFrame", "XelaDecoder", "XelaClient", "XelaStats", "backoff_delays"]

log = logging.getLogger(__name__)


def backoff_delays(initial: float, cap: float):
    """Reconnection delays ``min(cap, initial · 2^k)``, k = 0, 1, 2, ... (s)."""
    d = initial
    while True:
        yield d
        d = min(2.0 * d, cap)


@dataclass(frozen=True)
class XelaStats:
    """Counters since the client started: ``accepted`` frames, ``rejected`` by reason,
    ``regressions`` (dropped: sequence not increasing), ``missed`` (sequence gaps),
    ``welcomes``, ``connections`` (successful handshakes), ``attempts`` (connection tries),
    ``stale_events``, ``callback_errors`` (``on_frame`` exceptions), ``internal_errors``
    (bugs caught per frame), ``rate_hz`` (accepted frames per second over the last
    ``rate_window``), ``connected``, ``last_error``."""

    accepted: int
    rejected: dict
    regressions: int
    missed: int
    welcomes: int
    connections: int
    attempts: int
    stale_events: int
    callback_errors: int
    internal_errors: int
    rate_hz: float
    connected: bool
    last_error: str

    @property
    def total_rejected(self) -> int:
        return int(sum(self.rejected.values()))


class XelaClient:
    """Client of one XELA server (see the module docstring).

    Args:
        url: ``ws://host:port`` of the server.
        calibration: counts → newtons and rotations (default: nominal, with a warning).
        use_server_calibration: use the server's ``calibrated`` field when a frame has it.
        tare_on_connect: tare over the first ``tare_frames`` frames of the first connection.
        retare_on_reconnect: also tare after every reconnection (only if the hand is at rest).
        tare_frames: frames averaged by a tare (``K``).
        stale_after: age (s) beyond which the newest frame is stale.
        backoff_initial, backoff_max: reconnection delays (s).
        max_frame_bytes: larger messages are rejected as ``oversized``.
        open_timeout: WebSocket handshake timeout (s).
        rate_window: window (s) of the rate estimate.
        on_frame: optional ``callable(XelaFrame)`` run in the client's thread for every accepted
            frame (keep it short: it delays the next frame); its exceptions are logged and
            counted in ``callback_errors``, never fatal.
    """

    def __init__(self, url: str = "ws://127.0.0.1:5000", *, calibration: XelaCalibration | None = None,
                 use_server_calibration: bool = True, tare_on_connect: bool = True,
                 retare_on_reconnect: bool = False, tare_frames: int = 50,
                 stale_after: float = 1.0, backoff_initial: float = 0.1, backoff_max: float = 5.0,
                 max_frame_bytes: int = DEFAULT_MAX_BYTES, open_timeout: float = 2.0, rate_window: float = 1.0,
                 on_frame=None):
        if not isinstance(url, str) or not url.startswith(("ws://", "wss://")):
            raise ValueError(f"url: expected ws://HOST:PORT, got {url!r}")
        for name, v in (("stale_after", stale_after), ("backoff_initial", backoff_initial),
                        ("backoff_max", backoff_max), ("open_timeout", open_timeout), ("rate_window", rate_window)):
            if not (isinstance(v, (int, float)) and v > 0 and np.isfinite(v)):
                raise ValueError(f"{name}: expected a positive number of seconds, got {v!r}")
        if backoff_max < backoff_initial:
            raise ValueError(f"backoff_max: expected >= backoff_initial {backoff_initial}, got {backoff_max}")
        if not (isinstance(tare_frames, int) and tare_frames >= 1):
            raise ValueError(f"tare_frames: expected an integer >= 1, got {tare_frames!r}")
        if not (isinstance(max_frame_bytes, int) and max_frame_bytes > 0):
            raise ValueError(f"max_frame_bytes: expected a positive integer, got {max_frame_bytes!r}")
        if calibration is None:
            log.warning("XelaClient: no calibration given; using nominal gains (700 counts/N) and signs")
        self.url = url
        self.decoder = XelaDecoder(calibration, use_server_calibration)
        self.layout = self.decoder.layout
        self.tare_on_connect, self.tare_frames = bool(tare_on_connect), tare_frames
        self.retare_on_reconnect = bool(retare_on_reconnect)
        self.stale_after = float(stale_after)
        self.backoff_initial, self.backoff_max = float(backoff_initial), float(backoff_max)
        self.max_frame_bytes, self.open_timeout = max_frame_bytes, float(open_timeout)
        self.rate_window = float(rate_window)
        if on_frame is not None and not callable(on_frame):
            raise ValueError(f"on_frame: expected a callable or None, got {type(on_frame).__name__}")
        self.on_frame = on_frame
        self._latest: XelaFrame | None = None
        self._lock = threading.Lock()
        self._cond = threading.Condition(self._lock)
        self._rejected = {r: 0 for r in REJECT_REASONS}
        self._n = dict(accepted=0, regressions=0, missed=0, welcomes=0, connections=0, attempts=0,
                       stale_events=0, callback_errors=0, internal_errors=0)
        self._arrivals: collections.deque = collections.deque(maxlen=4096)
        self._connected, self._last_error = False, ""
        self._last_seq: int | None = None
        self._tare_sum: np.ndarray | None = None
        self._tare_left, self._tare_k = 0, tare_frames
        self._tare_waiters: list[concurrent.futures.Future] = []
        self._loop: asyncio.AbstractEventLoop | None = None
        self._task: asyncio.Task | None = None
        self._thread: threading.Thread | None = None

    # synchronous accessors (any thread) ---------------------------------------------------
    def latest(self) -> XelaFrame | None:
        """The newest accepted frame, or ``None`` before the first one."""
        return self._latest

    def age(self, now: float | None = None) -> float:
        """Seconds since the newest frame arrived (``inf`` before the first)."""
        f = self._latest
        return float("inf") if f is None else f.age(now)

    def is_stale(self, now: float | None = None) -> bool:
        """True when there is no frame or the newest is older than ``stale_after``."""
        return self.age(now) > self.stale_after

    def stats(self) -> XelaStats:
        with self._lock:
            now = time.monotonic()
            recent = [t for t in self._arrivals if now - t <= self.rate_window]
            rate = (len(recent) - 1) / (recent[-1] - recent[0]) if len(recent) > 1 and recent[-1] > recent[0] else 0.0
            return XelaStats(rejected=dict(self._rejected), rate_hz=rate, connected=self._connected,
                             last_error=self._last_error, **self._n)

    def wait_for(self, predicate, timeout: float) -> bool:
        """Block until ``predicate(stats)`` holds (checked on every frame and reject); False on timeout."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while True:
                if predicate(self._stats_locked()):
                    return True
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._cond.wait(min(left, 0.05))

    def _stats_locked(self) -> XelaStats:
        return XelaStats(rejected=dict(self._rejected), rate_hz=0.0, connected=self._connected,
                         last_error=self._last_error, **self._n)

    def request_tare(self, frames: int | None = None) -> concurrent.futures.Future:
        """Start a tare over the next ``frames`` accepted frames (default ``tare_frames``);
        the future resolves to the new offset ``(T, 3)`` (counts). The robot must be at rest."""
        k = self.tare_frames if frames is None else int(frames)
        if k < 1:
            raise ValueError(f"frames: expected >= 1, got {frames!r}")
        fut: concurrent.futures.Future = concurrent.futures.Future()
        with self._lock:
            self._tare_sum = np.zeros((self.layout.num_taxels, 3))
            self._tare_left = self._tare_k = k
            self._tare_waiters.append(fut)
        return fut

    def tare(self, frames: int | None = None, timeout: float = 10.0) -> np.ndarray:
        """Blocking :meth:`request_tare` (from a thread other than the client's loop)."""
        return self.request_tare(frames).result(timeout)

    # background thread --------------------------------------------------------------------
    def start(self) -> "XelaClient":
        """Run the client in a daemon thread with its own event loop; returns ``self``."""
        if self._thread is not None:
            raise RuntimeError("XelaClient.start: already started")
        ready = threading.Event()

        def main():
            loop = asyncio.new_event_loop()
            self._loop = loop
            self._task = loop.create_task(self.run())
            ready.set()
            try:
                loop.run_until_complete(self._task)
            except asyncio.CancelledError:
                pass
            finally:
                loop.close()

        self._thread = threading.Thread(target=main, name="xela-client", daemon=True)
        self._thread.start()
        ready.wait()
        return self

    def stop(self, timeout: float = 5.0) -> None:
        """Stop the background thread (closes the connection)."""
        if self._thread is None:
            return
        if self._loop is not None and self._task is not None and not self._loop.is_closed():
            self._loop.call_soon_threadsafe(self._task.cancel)
        self._thread.join(timeout)
        self._thread = None

    def __enter__(self) -> "XelaClient":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    # the asynchronous loop ----------------------------------------------------------------
    async def run(self) -> None:
        """Connect, receive, reconnect with capped back-off, forever (until cancelled)."""
        from websockets.asyncio.client import connect
        from websockets.exceptions import WebSocketException

        delays = backoff_delays(self.backoff_initial, self.backoff_max)
        watchdog = asyncio.create_task(self._watch_stale())
        try:
            while True:
                got_frame = False
                with self._lock:
                    self._n["attempts"] += 1
                try:
                    async with connect(self.url, max_size=4 * self.max_frame_bytes, open_timeout=self.open_timeout,
                                       compression=None, ping_interval=None, close_timeout=1.0) as ws:
                        self._on_connect()
                        async for message in ws:
                            if self._handle_safely(message, time.monotonic()) and not got_frame:
                                got_frame = True
                                delays = backoff_delays(self.backoff_initial, self.backoff_max)
                    reason = "closed by server"
                except (OSError, asyncio.TimeoutError, WebSocketException) as e:
                    reason = f"{type(e).__name__}: {e}"
                with self._cond:
                    self._connected, self._last_error = False, reason
                    self._cond.notify_all()
                delay = next(delays)
                log.info("xela: disconnected from %s (%s); retrying in %.2f s", self.url, reason, delay)
                await asyncio.sleep(delay)
        finally:
            watchdog.cancel()

    async def _watch_stale(self) -> None:
        was_stale = False
        while True:
            await asyncio.sleep(self.stale_after / 4)
            stale = self._latest is not None and self.is_stale()
            if stale and not was_stale:
                with self._lock:
                    self._n["stale_events"] += 1
                log.warning("xela: newest frame is %.2f s old (stale_after %.2f s)", self.age(), self.stale_after)
            was_stale = stale

    def _on_connect(self) -> None:
        with self._cond:
            self._connected = True
            self._n["connections"] += 1
            self._last_seq = None
            first = self._n["connections"] == 1
            if self.tare_on_connect and (first or self.retare_on_reconnect) and self._tare_left == 0:
                self._tare_sum = np.zeros((self.layout.num_taxels, 3))
                self._tare_left = self._tare_k = self.tare_frames
            self._cond.notify_all()

    def _handle_safely(self, message, arrival: float) -> bool:
        """:meth:`_handle`, with any unexpected error logged and counted (``internal_errors``)
        instead of ending the receive loop."""
        try:
            return self._handle(message, arrival)
        except Exception:
            log.exception("xela: internal error on a frame")
            with self._lock:
                self._n["internal_errors"] += 1
            return False

    def _handle(self, message, arrival: float) -> bool:
        """Process one message; True if it was accepted as a frame."""
        try:
            raw = parse_frame(message, self.layout, self.max_frame_bytes)
        except FrameError as e:
            with self._cond:
                self._rejected[e.reason] += 1
                self._cond.notify_all()
            return False
        with self._cond:
            if raw is None:
                self._n["welcomes"] += 1
                return False
            if self._last_seq is not None and raw.seq <= self._last_seq:
                self._n["regressions"] += 1
                self._cond.notify_all()
                return False
            if self._last_seq is not None:
                self._n["missed"] += raw.seq - self._last_seq - 1
            self._last_seq = raw.seq
            self._tare_step(raw)
        frame = self.decoder.decode(raw, arrival)
        with self._cond:
            self._latest = frame
            self._n["accepted"] += 1
            self._arrivals.append(arrival)
            self._cond.notify_all()
        if self.on_frame is not None:
            try:
                self.on_frame(frame)
            except Exception:
                log.exception("xela: on_frame callback failed")
                with self._lock:
                    self._n["callback_errors"] += 1
        return True

    def _tare_step(self, raw: RawFrame) -> None:
        if self._tare_left <= 0:
            return
        self._tare_sum += raw.counts
        self._tare_left -= 1
        if self._tare_left == 0:
            offset = self._tare_sum / self._tare_k
            # taxels absent from the frames keep their previous offset
            offset = np.where(raw.valid[:, None], offset, self.decoder.offset)
            self.decoder.set_offset(offset)
            waiters, self._tare_waiters = self._tare_waiters, []
            for fut in waiters:
                if not fut.done():
                    fut.set_result(offset.copy())
