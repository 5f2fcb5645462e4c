"""What the XELA client counts (:class:`XelaStats`), how it explains a stream in one paragraph
(:func:`explain`), and its reconnection delays (:func:`backoff_delays`)."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["XelaStats", "backoff_delays", "explain"]


def backoff_delays(initial: float, cap: float):
    """Reconnection delays ``min(cap, initial · 2^k)``, k = 0, 1, 2, ... (s)."""
    d = initial
    while True:
        yield d
        d = min(2.0 * d, cap)


@dataclass(frozen=True)
class XelaStats:
    """Counters since the client started: ``accepted`` frames, ``rejected`` by reason,
    ``regressions`` (dropped: sequence backwards, or repeated without the time advancing),
    ``repeats`` (accepted with a repeated sequence but a later time), ``missed`` (sequence gaps),
    ``timeouts`` (connections closed after ``recv_timeout`` without a message),
    ``reject_examples`` reason → ``"detail | start of the message"`` (the latest),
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
    repeats: int = 0
    timeouts: int = 0
    reject_examples: dict = None

    @property
    def total_rejected(self) -> int:
        return int(sum(self.rejected.values()))


def explain(st: XelaStats, recv_timeout: float) -> str:
    """What arrived and why it was refused: connections, welcomes, accepted, timeouts, drops,
    repeats, every reject reason with its count and latest example, the last disconnect."""
    parts = [f"{st.attempts} connection attempts, {st.connections} connected",
             f"{st.welcomes} welcome frames", f"{st.accepted} frames accepted"]
    if st.timeouts:
        parts.append(f"{st.timeouts} connections silent for {recv_timeout:g} s (stalled)")
    if st.regressions:
        parts.append(f"{st.regressions} dropped for their sequence number")
    if st.repeats:
        parts.append(f"{st.repeats} with a repeated sequence number accepted")
    examples = st.reject_examples or {}
    for reason, n in sorted(st.rejected.items(), key=lambda kv: -kv[1]):
        if n:
            parts.append(f"{n} rejected as {reason} (e.g. {examples.get(reason, '')})")
    if st.last_error:
        parts.append(f"last disconnect: {st.last_error}")
    return "; ".join(parts)
