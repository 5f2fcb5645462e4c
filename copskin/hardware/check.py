"""The analysis behind ``copskin hw check`` (the bring-up of a real hand's XELA server; the
command is :mod:`copskin.cli.hw`).

- :func:`analyze_idle` — statistics of an idle window (:class:`IdleReport`): stream rate
  ``(n − 1) / (t_last − t_first)`` over the arrival times; sequence steps; per taxel the idle
  level (mean counts per axis), the noise (standard deviation over the window), *dead* taxels
  (an axis pinned at 0 or 65535), *stuck* taxels (no change on any axis over the window,
  ≥ 10 frames; real taxels always show some noise), the spread (max − min) and temperatures;
- :func:`detect_press` — the sign test (:class:`PressResult`): the pressed taxel is the one
  whose z counts move most, ``|Δz| ≥ max(200, 20 σ)`` for 3 consecutive frames. Counts rising
  under a press give the library's z sign −1 (a press is ``f_T,z < 0``: the taxel z axis is
  the outward normal and forces act on the link), falling +1. When the server sends
  ``calibrated``, its z sign under the same press gives ``server.calibrated_sign``
  (library = sign · server);
- :func:`calibration_from_check` — the calibration file the client and ``copskin deploy``
  read: offsets = the idle means (a tare), the measured z sign on every taxel, the nominal
  gains (``nominal: true`` until gains are measured), the temperature at the tare as
  ``ref_k``, ``server.sensor_keys`` when the server keys by position, the dead and stuck
  taxels as ``masked`` (read as absent), and ``server.use_calibrated: false``.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

__all__ = ["IdleReport", "analyze_idle", "detect_press", "PressResult", "calibration_from_check"]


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
