"""Sensor delay from two time series of the same events, by cross-correlation.

Given a reference signal ``a(t)`` (e.g. the joint-torque change ``‖τ − τ_idle‖``, which reacts
to a touch at once) and a delayed one ``b(t) ≈ k a(t − D) + noise`` (e.g. the largest taxel
force), both resampled onto one uniform grid of step ``dt``:

* each signal is standardised (mean removed, unit variance) after an optional first
  difference (``onsets=True``: only changes count, so different levels or gains do not matter);
* the cross-correlation ``c(k) = Σ_t a(t) b(t + k)`` over lags ``|k| ≤ max_lag / dt`` (FFT);
* the peak ``k*`` is refined to sub-sample resolution by the vertex of the parabola through
  ``c(k* − 1), c(k*), c(k* + 1)``: ``D = dt (k* + ½ (c₋ − c₊) / (c₋ − 2c₀ + c₊))``.

A positive ``D`` means ``b`` lags ``a``. Units: seconds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["DelayEstimate", "estimate_delay", "resample_uniform"]


@dataclass(frozen=True)
class DelayEstimate:
    """``delay`` (s, positive: the second signal lags), ``peak`` (normalised correlation at
    the peak, in [−1, 1]), ``dt`` the grid step (s)."""

    delay: float
    peak: float
    dt: float


def resample_uniform(time, values, dt: float | None = None):
    """``(t_uniform, values_uniform)``: linear interpolation onto a uniform grid (default step:
    the median step of ``time``)."""
    t = np.asarray(time, dtype=np.float64)
    v = np.asarray(values, dtype=np.float64)
    if t.ndim != 1 or v.shape != t.shape:
        raise ValueError(f"resample_uniform: expected time and values of the same shape (T,), got {t.shape}, {v.shape}")
    if len(t) < 4 or np.any(np.diff(t) <= 0):
        raise ValueError("resample_uniform time: expected at least 4 strictly increasing timestamps")
    dt = float(np.median(np.diff(t))) if dt is None else float(dt)
    grid = np.arange(t[0], t[-1] + 0.5 * dt, dt)
    return grid, np.interp(grid, t, v)


def _prep(x: np.ndarray, onsets: bool) -> np.ndarray:
    x = np.diff(x) if onsets else x
    x = x - x.mean()
    s = x.std()
    if not s > 0:
        raise ValueError("estimate_delay: a signal is constant; no event to align")
    return x / s


def estimate_delay(reference, delayed, dt: float, max_lag: float = 0.5, onsets: bool = False) -> DelayEstimate:
    """Delay (s) of ``delayed`` behind ``reference`` (two uniformly sampled ``(T,)`` signals
    on the same grid of step ``dt`` s); see the module docstring."""
    a = np.asarray(reference, dtype=np.float64)
    b = np.asarray(delayed, dtype=np.float64)
    if a.ndim != 1 or a.shape != b.shape:
        raise ValueError(f"estimate_delay: expected two signals of the same shape (T,), got {a.shape}, {b.shape}")
    if not (dt > 0 and np.isfinite(dt)):
        raise ValueError(f"estimate_delay dt: expected a positive step in seconds, got {dt}")
    if not (np.isfinite(a).all() and np.isfinite(b).all()):
        raise ValueError("estimate_delay: signals contain NaN or Inf")
    if len(a) < 8:
        raise ValueError(f"estimate_delay: expected at least 8 samples, got {len(a)}")
    a, b = _prep(a, onsets), _prep(b, onsets)
    n = len(a)
    L = int(min(n - 2, max(2, round(max_lag / dt))))
    size = 1 << int(np.ceil(np.log2(2 * n)))
    c = np.fft.irfft(np.conj(np.fft.rfft(a, size)) * np.fft.rfft(b, size), size)
    lags = np.arange(-L, L + 1)
    cc = c[lags % size] / n
    k = int(np.argmax(cc))
    frac = 0.0
    if 0 < k < len(cc) - 1:
        cm, c0, cp = cc[k - 1], cc[k], cc[k + 1]
        den = cm - 2 * c0 + cp
        if den < 0:
            frac = float(np.clip(0.5 * (cm - cp) / den, -0.5, 0.5))
    return DelayEstimate(delay=float((lags[k] + frac) * dt), peak=float(cc[k]), dt=float(dt))
