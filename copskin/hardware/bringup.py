"""Start-up steps shared by ``copskin deploy`` and ``copskin hw check``: first frame, stream
rate, tare at rest, the watchdog's data age.

* :func:`first_frame` — wait for the first accepted frame, or fail with what *did* arrive and
  why it was refused (:meth:`~copskin.hardware.xela.XelaClient.explain`);
* :func:`measure_rate` — the stream rate (Hz) from the arrival times over a window:
  ``(n − 1) / (t_last − t_first)`` over the ``n`` frames accepted in it;
* :func:`tare_at_rest` — a tare over a quiet window (:class:`~copskin.hardware.tare.TareWindow`),
  refused with a clear message when the hand is not at rest;
* :func:`derive_max_age` — the largest data age the watchdog accepts, from the stream period:
  ``max(floor, periods / rate_hz)``. The newest frame's age at a control tick is uniform in
  ``[0, 1/rate)`` plus transport jitter, so ``periods = 2.5`` tolerates one late or lost frame;
  a fixed 0.1 s would hold half the ticks of a 5 Hz server.
"""

from __future__ import annotations

import time

from .tare import NotAtRest

__all__ = ["BringupError", "first_frame", "measure_rate", "tare_at_rest", "derive_max_age"]


class BringupError(RuntimeError):
    """A start-up step failed; the message says what arrived and what to do."""


def first_frame(client, timeout: float = 10.0):
    """The first accepted :class:`~copskin.hardware.decoder.XelaFrame` within ``timeout`` s."""
    if not client.wait_for(lambda _s: client.latest() is not None, timeout):
        raise BringupError(f"no valid frame from {client.url} within {timeout:g} s: {client.explain()}")
    return client.latest()


def measure_rate(client, seconds: float = 1.0, min_frames: int = 3) -> float:
    """Frames per second accepted over the next ``seconds``: ``(n₁ − n₀) / (a₁ − a₀)`` with
    ``n`` the accepted count and ``a`` the newest frame's arrival at both ends (waits up to
    ``3 × seconds`` for ``min_frames``); raises :class:`BringupError` when too slow to measure."""
    if not seconds > 0:
        raise ValueError(f"seconds: expected > 0, got {seconds!r}")
    f0, n0 = client.latest_counted()
    if f0 is None:
        f0 = first_frame(client, 3 * seconds)
        f0, n0 = client.latest_counted()
    time.sleep(seconds)
    client.wait_for(lambda s: s.accepted >= n0 + min_frames, 2 * seconds)
    f1, n1 = client.latest_counted()
    if n1 - n0 < min_frames - 1 or f1.arrival <= f0.arrival:
        raise BringupError(f"stream from {client.url}: only {n1 - n0} frames in {3 * seconds:g} s; "
                           f"{client.explain()}")
    return (n1 - n0) / (f1.arrival - f0.arrival)


def tare_at_rest(client, frames: int, timeout: float | None = None):
    """Tare over ``frames`` frames; the client's ``tare_max_spread`` decides what is at rest.
    Returns the offset ``(T, 3)``; raises :class:`BringupError` when not at rest or too slow."""
    import concurrent.futures

    fut = client.request_tare(frames)
    try:
        return fut.result(timeout)
    except NotAtRest as e:
        raise BringupError(f"tare refused: {e}") from None
    except concurrent.futures.TimeoutError:
        raise BringupError(f"tare: {frames} frames did not arrive within {timeout:g} s; {client.explain()}") from None


def derive_max_age(rate_hz: float, floor: float = 0.1, periods: float = 2.5) -> float:
    """``max(floor, periods / rate_hz)`` seconds (module docstring)."""
    if not (rate_hz > 0):
        raise ValueError(f"rate_hz: expected a positive stream rate, got {rate_hz!r}")
    return max(float(floor), float(periods) / float(rate_hz))
