"""Replay clock of a recording, and the force traces' ring buffer.

:class:`Timeline`: a recording's row times ``t_0 ≤ t_1 ≤ … ≤ t_{N−1}`` (s) played back at
``speed`` (× real time), paused or running, looping or stopping at the end. Times are
relative to the first row, ``τ_i = t_i − t_0 ∈ [0, D]`` with ``D = τ_{N−1}``. The row shown at
playback time ``τ`` is ``index_at(τ) = max{i : τ_i ≤ τ + 1 µs}`` (clamped to ``[0, N−1]``), and the
time slider, which moves over row indices, maps back by ``time_of(i) = τ_i``. The playback
time at wall time ``w`` is ``τ_a + speed · (w − w_a)`` from the last anchor ``(w_a, τ_a)`` set
by a seek, a speed change, a pause or a resume; when looping it wraps modulo ``D + dt`` (the
last row is shown for one median period ``dt`` before the first comes back).

:class:`Trace`: the last ``seconds`` of per-module values ``(M,)`` with their times, for the
force plot; times are made relative to the newest sample (``−seconds … 0``).
"""

from __future__ import annotations

import collections
import math
import threading

import numpy as np

__all__ = ["Timeline", "Trace", "TIME_EPS"]

#: s: a row is shown from ``τ_i − TIME_EPS`` on, so that sums of float periods land on their row
TIME_EPS = 1e-6


class Timeline:
    """Playback over row times (module docstring).

    Args:
        times: ``(N,)`` row times in seconds, non-decreasing, finite, ``N ≥ 1``.
        speed: playback speed (> 0, × real time).
        loop: wrap at the end (else stop on the last row).
    """

    def __init__(self, times, speed: float = 1.0, loop: bool = True):
        t = np.asarray(times, dtype=np.float64)
        if t.ndim != 1 or len(t) == 0:
            raise ValueError(f"times: expected a non-empty 1-D array of seconds, got shape {t.shape}")
        if not np.all(np.isfinite(t)):
            raise ValueError("times: contains NaN or Inf")
        if np.any(np.diff(t) < 0):
            raise ValueError(f"times: expected non-decreasing row times, row {int(np.argmax(np.diff(t) < 0)) + 1} "
                             f"goes back")
        self.tau = t - t[0]
        self.duration = float(self.tau[-1])
        dt = np.diff(t)
        dt = dt[dt > 0]
        self.dt = float(np.median(dt)) if len(dt) else 0.0
        self.loop = bool(loop)
        self._check_speed(speed)
        self.speed = float(speed)
        self.paused = False
        self._anchor_wall: float | None = None
        self._anchor_tau = 0.0
        self._lock = threading.RLock()  # the page's controls and the viewer's thread both use it

    def __len__(self) -> int:
        return len(self.tau)

    @staticmethod
    def _check_speed(speed) -> None:
        if not (isinstance(speed, (int, float)) and math.isfinite(speed) and speed > 0):
            raise ValueError(f"speed: expected a finite number > 0, got {speed!r}")

    def index_at(self, tau: float) -> int:
        """The row shown at playback time ``tau`` s: the last row with ``τ_i ≤ tau``."""
        if not math.isfinite(tau):
            raise ValueError(f"tau: expected a finite time in seconds, got {tau!r}")
        return int(np.clip(np.searchsorted(self.tau, tau + TIME_EPS, side="right") - 1, 0, len(self.tau) - 1))

    def time_of(self, index: int) -> float:
        """Playback time ``τ_i`` s of row ``index`` (the slider's value → time)."""
        if not (isinstance(index, (int, np.integer)) and 0 <= index < len(self.tau)):
            raise ValueError(f"index: expected a row in [0, {len(self.tau) - 1}], got {index!r}")
        return float(self.tau[index])

    def position(self, wall: float) -> float:
        """Playback time at wall-clock ``wall`` s (starts at 0 on the first call)."""
        with self._lock:
            return self._position(wall)

    def _position(self, wall: float) -> float:
        if self._anchor_wall is None:
            self._anchor_wall = wall
        if self.paused:
            return self._anchor_tau
        tau = self._anchor_tau + self.speed * (wall - self._anchor_wall)
        period = self.duration + self.dt
        if self.loop and period > 0:
            return tau % period
        return min(tau, self.duration)

    def index(self, wall: float) -> int:
        """The row to show at wall-clock ``wall``."""
        return self.index_at(self.position(wall))

    def _anchor(self, wall: float, tau: float) -> None:
        self._anchor_wall, self._anchor_tau = wall, tau

    def seek(self, tau: float, wall: float) -> None:
        """Jump to playback time ``tau`` (clamped to ``[0, D]``) at wall time ``wall``."""
        if not math.isfinite(tau):
            raise ValueError(f"tau: expected a finite time in seconds, got {tau!r}")
        with self._lock:
            self._anchor(wall, float(np.clip(tau, 0.0, self.duration)))

    def seek_index(self, index: int, wall: float) -> None:
        """Jump to row ``index`` (the slider)."""
        self.seek(self.time_of(index), wall)

    def set_speed(self, speed: float, wall: float) -> None:
        self._check_speed(speed)
        with self._lock:
            self._anchor(wall, self._position(wall))
            self.speed = float(speed)

    def pause(self, wall: float) -> None:
        with self._lock:
            if not self.paused:
                self._anchor(wall, self._position(wall))
                self.paused = True

    def resume(self, wall: float) -> None:
        with self._lock:
            if self.paused:
                self.paused = False
                self._anchor(wall, self._anchor_tau)


class Trace:
    """The last ``seconds`` of ``(M,)`` samples (module docstring)."""

    def __init__(self, num: int, seconds: float = 5.0, maxlen: int = 2000):
        if not (isinstance(num, int) and num >= 1):
            raise ValueError(f"num: expected an integer >= 1, got {num!r}")
        if not (math.isfinite(seconds) and seconds > 0):
            raise ValueError(f"seconds: expected a finite number > 0, got {seconds!r}")
        self.num, self.seconds = num, float(seconds)
        self._t: collections.deque = collections.deque(maxlen=maxlen)
        self._v: collections.deque = collections.deque(maxlen=maxlen)

    def clear(self) -> None:
        self._t.clear()
        self._v.clear()

    def add(self, t: float, values) -> None:
        """Append the sample ``values (M,)`` at time ``t`` s; a time going back clears the trace
        (a replay that looped or was seeked)."""
        v = np.asarray(values, dtype=np.float64)
        if v.shape != (self.num,):
            raise ValueError(f"values: expected shape ({self.num},), got {v.shape}")
        if self._t and t < self._t[-1]:
            self.clear()
        if self._t and t == self._t[-1]:
            self._v[-1] = v
            return
        self._t.append(float(t))
        self._v.append(v)
        while self._t and self._t[0] < t - self.seconds:
            self._t.popleft()
            self._v.popleft()

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """``(times (K,) s relative to the newest sample, values (K, M))``."""
        if not self._t:
            return np.zeros(0), np.zeros((0, self.num))
        t = np.array(self._t)
        return t - t[-1], np.stack(self._v)
