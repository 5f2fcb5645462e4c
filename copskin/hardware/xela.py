"""Asynchronous WebSocket client for the XELA server, with a synchronous ``latest()``.

Pipeline per message (all in the client's background event loop):

1. :func:`~copskin.hardware.protocol.parse_frame` validates it (the welcome frame is
   skipped) and reorders the stream into module order through the explicit index map.
   Rejects are counted by reason and *logged*: the first of each reason at once, then at most
   one line per reason every ``reject_log_period`` seconds with the count since, each with
   the reason's detail and the start of the offending message; :meth:`XelaClient.explain`
   says in one paragraph what arrived and why it was refused;
2. sequence: a frame whose ``message`` increases is accepted (gaps counted as ``missed``; the
   counter restarts on every connection: a restarted server counts from its own start); a
   frame that repeats the last ``message`` is accepted when its server ``time`` advances
   (``repeats``; some servers, the vendor's simulator among them, never increment
   ``message``; warned once per connection), else dropped; a frame whose ``message`` goes
   backwards is dropped (``regressions`` counts every dropped frame; logged like rejects);
3. counts → taxel-frame newtons ``sign · (counts − offset) / gain`` (or, only with
   ``use_server_calibration``, the server's ``calibrated`` field in the library's sign
   convention), then sensor frame ``f_S = R_i f_T`` (:class:`~.decoder.XelaDecoder`);
4. the :class:`XelaFrame` becomes ``latest()``: one attribute assignment, so a control loop
   in another thread reads a complete frame without locks.

Tare: the offset is replaced by the mean of the counts of ``tare_frames`` consecutive
accepted frames (:class:`~.tare.TareWindow`: refused with :class:`~.tare.NotAtRest` when a
taxel's spread over the window exceeds ``tare_max_spread``): on the first connection
(``tare_on_connect``; on every reconnection too only with ``retare_on_reconnect``, since the
hand may be in contact by then) and on :meth:`XelaClient.tare`.
Staleness: :meth:`XelaClient.is_stale` is true when the newest frame arrived more than
``stale_after`` seconds ago (monotonic clock, evaluated at call time, so a control loop that
calls it each period sees a stall within one period of ``stale_after``); the background loop
also logs one warning per stale episode. A connection that delivers no message for
``recv_timeout`` seconds (a stalled server with its socket open) is closed (``timeouts``), as
is one whose server stops answering WebSocket pings (``ping_interval``, ``ping_timeout``).
Reconnection: after any failure, close or timeout the client waits ``backoff_initial · 2^k``
seconds, capped at ``backoff_max``; ``k`` resets once a connection delivers a valid frame.
"""

from __future__ import annotations

import asyncio
import collections
import concurrent.futures
import logging
import threading
import time

import numpy as np

from .calibration import XelaCalibration
from .decoder import XelaDecoder, XelaFrame
from .protocol import DEFAULT_MAX_BYTES, REJECT_REASONS, FrameError, RawFrame, parse_frame
from .tare import DEFAULT_MAX_SPREAD, NotAtRest, TareWindow
from .xela_stats import XelaStats, backoff_delays, explain

__all__ = ["XelaFrame", "XelaDecoder", "XelaClient", "XelaStats", "NotAtRest", "backoff_delays"]

log = logging.getLogger(__name__)


class XelaClient:
    """Client of one XELA server (see the module docstring).

    Args:
        url: ``ws://host:port`` of the server.
        calibration: counts → newtons and rotations (default: nominal, with a warning).
        use_server_calibration: use the server's ``calibrated`` field (every frame must have
            it) instead of the counts; default: the calibration's ``use_server`` (off).
        tare_on_connect: tare over the first ``tare_frames`` frames of the first connection.
        retare_on_reconnect: also tare after every reconnection (only if the hand is at rest).
        tare_frames: frames averaged by a tare (``K``).
        stale_after: age (s) beyond which the newest frame is stale.
        backoff_initial, backoff_max: reconnection delays (s).
        max_frame_bytes: larger messages are rejected as ``oversized``.
        open_timeout: WebSocket handshake timeout (s).
        rate_window: window (s) of the rate estimate.
        recv_timeout: a connection with no message for this long is closed and retried (s).
        ping_interval, ping_timeout: WebSocket keep-alive pings (s; ``None`` turns them off).
        tare_max_spread: a tare is refused (offsets kept, a warning logged, the tare's future
            raises :class:`~.tare.NotAtRest`) when a taxel moves more than this many counts over
            the window (default 150 ≈ 0.2 N nominal); ``None`` accepts any window.
        reject_log_period: at most one log line per reject reason per this many seconds.
        clock: the clock of frame arrivals (default ``time.monotonic``; a stepped world passes its
            simulated clock, so every age is in its time).
        on_frame: optional ``callable(XelaFrame)`` run in the client's thread for every accepted
            frame (keep it short: it delays the next frame); its exceptions are logged and
            counted in ``callback_errors``, never fatal.
    """

    def __init__(self, url: str = "ws://127.0.0.1:5000", *, calibration: XelaCalibration | None = None,
                 use_server_calibration: bool | None = None, tare_on_connect: bool = True,
                 retare_on_reconnect: bool = False, tare_frames: int = 50,
                 stale_after: float = 1.0, backoff_initial: float = 0.1, backoff_max: float = 5.0,
                 max_frame_bytes: int = DEFAULT_MAX_BYTES, open_timeout: float = 2.0, rate_window: float = 1.0,
                 on_frame=None, recv_timeout: float = 2.0, ping_interval: float | None = 5.0,
                 ping_timeout: float | None = 5.0, tare_max_spread: float | None = DEFAULT_MAX_SPREAD,
                 reject_log_period: float = 5.0, clock=time.monotonic):
        if not callable(clock):
            raise ValueError(f"clock: expected a callable returning seconds, got {type(clock).__name__}")
        self.clock = clock
        if not isinstance(url, str) or not url.startswith(("ws://", "wss://")):
            raise ValueError(f"url: expected ws://HOST:PORT, got {url!r}")
        for name, v in (("stale_after", stale_after), ("backoff_initial", backoff_initial),
                        ("backoff_max", backoff_max), ("open_timeout", open_timeout), ("rate_window", rate_window),
                        ("recv_timeout", recv_timeout), ("reject_log_period", reject_log_period),
                        ("ping_interval", 1.0 if ping_interval is None else ping_interval),
                        ("ping_timeout", 1.0 if ping_timeout is None else ping_timeout)):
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
        self.recv_timeout, self.reject_log_period = float(recv_timeout), float(reject_log_period)
        self.ping_interval, self.ping_timeout = ping_interval, ping_timeout
        if tare_max_spread is not None and not (tare_max_spread > 0 and np.isfinite(tare_max_spread)):
            raise ValueError(f"tare_max_spread: expected a positive number of counts or None, got {tare_max_spread!r}")
        self.tare_max_spread = tare_max_spread
        if on_frame is not None and not callable(on_frame):
            raise ValueError(f"on_frame: expected a callable or None, got {type(on_frame).__name__}")
        self.on_frame = on_frame
        self._latest: XelaFrame | None = None
        self._lock = threading.Lock()
        self._cond = threading.Condition(self._lock)
        self._rejected = {r: 0 for r in REJECT_REASONS}
        self._n = dict(accepted=0, regressions=0, missed=0, welcomes=0, connections=0, attempts=0,
                       stale_events=0, callback_errors=0, internal_errors=0, repeats=0, timeouts=0)
        self._examples: dict = {}
        self._reject_logged: dict = {}  # reason -> (monotonic time of the last log line, count then)
        self._last_time: float | None = None
        self._repeat_warned = False
        self._arrivals: collections.deque = collections.deque(maxlen=4096)
        self._connected, self._last_error = False, ""
        self._last_seq: int | None = None
        self._tare: TareWindow | None = None
        #: ``(T, 3)`` per-axis standard deviation (counts) over the last accepted tare, or None
        self.tare_noise: np.ndarray | None = None
        self._tare_waiters: list[concurrent.futures.Future] = []
        self._loop: asyncio.AbstractEventLoop | None = None
        self._task: asyncio.Task | None = None
        self._thread: threading.Thread | None = None

    # synchronous accessors (any thread) ---------------------------------------------------
    def latest(self) -> XelaFrame | None:
        """The newest accepted frame, or ``None`` before the first one."""
        return self._latest

    def latest_counted(self) -> tuple[XelaFrame | None, int]:
        """``(latest(), accepted)`` read together (the count includes that frame)."""
        with self._lock:
            return self._latest, self._n["accepted"]

    def age(self, now: float | None = None) -> float:
        """Seconds since the newest frame arrived (``inf`` before the first)."""
        f = self._latest
        return float("inf") if f is None else f.age(self.clock() if now is None else now)

    def is_stale(self, now: float | None = None) -> bool:
        """True when there is no frame or the newest is older than ``stale_after``."""
        return self.age(now) > self.stale_after

    def stats(self) -> XelaStats:
        with self._lock:
            now = self.clock()
            recent = [t for t in self._arrivals if now - t <= self.rate_window]
            rate = (len(recent) - 1) / (recent[-1] - recent[0]) if len(recent) > 1 and recent[-1] > recent[0] else 0.0
            return XelaStats(rejected=dict(self._rejected), rate_hz=rate, connected=self._connected,
                             last_error=self._last_error, reject_examples=dict(self._examples), **self._n)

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
                         last_error=self._last_error, reject_examples=dict(self._examples), **self._n)

    def explain(self) -> str:
        """One paragraph: what arrived from the server and why it was refused (for errors)."""
        return explain(self.stats(), self.recv_timeout)

    def request_tare(self, frames: int | None = None) -> concurrent.futures.Future:
        """Start a tare over the next ``frames`` accepted frames (default ``tare_frames``);
        the future resolves to the new offset ``(T, 3)`` (counts). The robot must be at rest."""
        k = self.tare_frames if frames is None else frames
        if not (isinstance(k, int) and k >= 1):
            raise ValueError(f"frames: expected an integer >= 1, got {frames!r}")
        fut: concurrent.futures.Future = concurrent.futures.Future()
        with self._lock:
            self._tare = TareWindow(self.layout, k, self.tare_max_spread)
            self._tare_waiters.append(fut)
        return fut

    def tare(self, frames: int | None = None, timeout: float = 10.0) -> np.ndarray:
        """Blocking :meth:`request_tare` (from a thread other than the client's loop); raises
        :class:`~.tare.NotAtRest` when the window was not quiet (the offset is kept)."""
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
                                       compression=None, ping_interval=self.ping_interval,
                                       ping_timeout=self.ping_timeout, close_timeout=1.0) as ws:
                        self._on_connect()
                        reason = "closed by server"
                        while True:
                            try:
                                message = await asyncio.wait_for(ws.recv(), self.recv_timeout)
                            except asyncio.TimeoutError:
                                reason = f"no message for {self.recv_timeout:g} s (stalled stream); reconnecting"
                                with self._lock:
                                    self._n["timeouts"] += 1
                                log.warning("xela: %s from %s", reason, self.url)
                                break
                            if self._handle_safely(message, self.clock()) and not got_frame:
                                got_frame = True
                                delays = backoff_delays(self.backoff_initial, self.backoff_max)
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
            self._last_seq = self._last_time = None
            self._repeat_warned = False
            first = self._n["connections"] == 1
            if self.tare_on_connect and (first or self.retare_on_reconnect) and self._tare is None:
                self._tare = TareWindow(self.layout, self.tare_frames, self.tare_max_spread)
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

    def _reject(self, e: FrameError, message) -> None:
        """Count a reject and log it, rate-limited per reason (module docstring)."""
        text = message if isinstance(message, str) else repr(bytes(message[:80])) if isinstance(
            message, (bytes, bytearray, memoryview)) else repr(message)
        example = f"{e.detail} | {text[:120]!r}"
        with self._cond:
            self._rejected[e.reason] += 1
            self._examples[e.reason] = example
            due = self._log_due(e.reason, self._rejected[e.reason])
            self._cond.notify_all()
        if due:
            log.warning("xela: rejected %d frame(s) as %s %s: %s", due[0], e.reason, due[1], example)

    def _log_due(self, key: str, n: int):
        """Rate limit of the log (call under the lock): ``None``, or ``(count since the last
        line, "so far" | "in the last X s")`` when a line for ``key`` is due."""
        now = time.monotonic()
        last = self._reject_logged.get(key)
        if last is not None and now - last[0] < self.reject_log_period:
            return None
        self._reject_logged[key] = (now, n)
        return (n, "so far") if last is None else (n - last[1], f"in the last {now - last[0]:.0f} s")

    def _handle(self, message, arrival: float) -> bool:
        """Process one message; True if it was accepted as a frame."""
        try:
            raw = parse_frame(message, self.layout, self.max_frame_bytes)
        except FrameError as e:
            self._reject(e, message)
            return False
        with self._cond:
            if raw is None:
                self._n["welcomes"] += 1
                self._cond.notify_all()
                return False
            last, last_t = self._last_seq, self._last_time
            repeat = last is not None and raw.seq == last and last_t is not None and raw.time > last_t
            drop = last is not None and raw.seq <= last and not repeat
            due, warn_repeat = None, False
            if drop:
                self._n["regressions"] += 1
                due = self._log_due("dropped", self._n["regressions"])
            elif repeat:
                self._n["repeats"] += 1
                warn_repeat, self._repeat_warned = not self._repeat_warned, True
            elif last is not None:
                self._n["missed"] += raw.seq - last - 1
            self._cond.notify_all()
        if drop:
            if due:
                log.warning("xela: dropped %d frame(s) %s whose sequence did not advance (e.g. message %d after %d, "
                            "server time %.4f after %.4f s)", due[0], due[1], raw.seq, last, raw.time,
                            last_t if last_t is not None else float("nan"))
            return False
        if warn_repeat:
            log.warning("xela: the server repeats 'message' %d; accepting frames whose server time advances "
                        "(%.4f -> %.4f s)", raw.seq, last_t, raw.time)
        try:
            frame = self.decoder.decode(raw, arrival)
        except FrameError as e:
            self._reject(e, message)
            return False
        with self._cond:
            self._last_seq, self._last_time = raw.seq, raw.time
            if self._tare_step(raw):  # this frame completed a tare: decode it with the new offset
                frame = self.decoder.decode(raw, arrival)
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

    def _tare_step(self, raw: RawFrame) -> bool:
        """Add ``raw`` to a running tare; True when it completed one and set a new offset."""
        w = self._tare
        if w is None:
            return False
        w.add(raw.counts, raw.valid, raw.temp)
        if not w.done:
            return False
        self._tare = None
        waiters, self._tare_waiters = self._tare_waiters, []
        try:
            offset, temp_ref = w.result(self.decoder.offset)
        except NotAtRest as e:
            log.warning("xela: tare refused, offsets unchanged: %s", e)
            for fut in waiters:
                if not fut.done():
                    fut.set_exception(e)
            return False
        self.decoder.set_offset(offset, temp_ref)
        self.tare_noise = w.noise
        for fut in waiters:
            if not fut.done():
                fut.set_result(offset.copy())
        return True
