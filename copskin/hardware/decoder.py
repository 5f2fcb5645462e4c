"""One validated XELA frame → newtons in the tactile core's frames (no network).

:class:`XelaDecoder` applies the calibration (:mod:`.calibration`) to a
:class:`~copskin.hardware.protocol.RawFrame`: taxel-frame forces
``f_T = sign · (counts − offset) / gain`` (counts temperature-corrected when the calibration
has coefficients and the frame a ``temp``), zero on taxels absent from the frame, then
sensor-frame forces ``f_S = R_i f_T``; taxels the calibration masks (dead or stuck) read
zero and ``valid = False``. One source per stream, never mixed: the counts, or —
only when asked (``use_server_calibration``, default the calibration file's
``server.use_calibrated``) — the server's ``calibrated`` newtons times the file's per-axis
``server.calibrated_sign``; a frame without ``calibrated`` is then rejected (``no_calibrated``).
The client (:mod:`.xela`) and the latency benchmark share it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .calibration import XelaCalibration
from .protocol import FrameError, Layout, RawFrame

__all__ = ["XelaFrame", "XelaDecoder"]


@dataclass(frozen=True, eq=False)
class XelaFrame:
    """One decoded frame, module order (``T = 368`` rows for the whole hand).

    ``seq`` server sequence number; ``time`` server Unix time (s); ``arrival`` client
    ``time.monotonic()`` (s) when the message arrived; ``counts (T, 3)`` uint16 raw counts;
    ``forces_t (T, 3)`` float64 N in each taxel's frame; ``forces (T, 3)`` float64 N in the
    module's sensor frame; ``valid (T,)`` bool taxels present; ``source`` ``"counts"`` or
    ``"calibrated"``; ``tared`` whether a tare offset (not the file's) was used; ``temp (T,)``
    K the server's per-taxel temperatures or ``None``; ``calibrated (T, 3)`` the server's own
    newtons as sent (its convention) or ``None``; ``format``, ``keys``, ``models``, ``hand``
    as in :class:`~copskin.hardware.protocol.RawFrame` (what the server is and how it was read).
    """

    seq: int
    time: float
    arrival: float
    counts: np.ndarray
    forces_t: np.ndarray
    forces: np.ndarray
    valid: np.ndarray
    source: str
    tared: bool
    layout: Layout = field(repr=False)
    temp: np.ndarray | None = None
    calibrated: np.ndarray | None = None
    format: str = ""
    keys: str = ""
    models: tuple = ()
    hand: str | None = None

    def module(self, name: str) -> np.ndarray:
        """Sensor-frame taxel forces ``(N, 3)`` of module ``name`` (a view)."""
        return self.forces[self.layout.slice(name)]

    def modules(self) -> dict[str, np.ndarray]:
        """Name → sensor-frame taxel forces ``(N, 3)`` for every module."""
        return self.layout.split(self.forces)

    def age(self, now: float | None = None) -> float:
        """Seconds since arrival (monotonic clock)."""
        return (time.monotonic() if now is None else now) - self.arrival


class XelaDecoder:
    """Synchronous counts → newtons step shared by the client and the benchmark."""

    def __init__(self, calibration: XelaCalibration | None = None, use_server_calibration: bool | None = None):
        self.calibration = XelaCalibration.nominal_for() if calibration is None else calibration
        if not isinstance(self.calibration, XelaCalibration):
            raise ValueError(f"calibration: expected an XelaCalibration, got {type(calibration).__name__}")
        self.layout = self.calibration.layout
        self.use_server_calibration = (self.calibration.use_server if use_server_calibration is None
                                       else bool(use_server_calibration))
        self.offset = self.calibration.offset.copy()
        self.temp_ref = self.calibration.temp_ref
        self.tared = False

    def set_offset(self, offset: np.ndarray, temp_ref: np.ndarray | None = None) -> None:
        """A tare: ``offset (T, 3)`` counts and, when the frames had ``temp``, the mean
        temperature over the tare (K), the reference of the temperature correction."""
        self.offset = np.asarray(offset, dtype=np.float64).reshape(self.layout.num_taxels, 3).copy()
        if temp_ref is not None:
            self.temp_ref = np.asarray(temp_ref, dtype=np.float64).reshape(self.layout.num_taxels).copy()
        self.tared = True

    def decode(self, raw: RawFrame, arrival: float) -> XelaFrame:
        if self.use_server_calibration:
            if raw.calibrated is None:
                raise FrameError("no_calibrated", "the server's calibration is required (server.use_calibrated) "
                                                  "but the frame has no 'calibrated'")
            forces_t, source = self.calibration.server_to_taxel_forces(raw.calibrated), "calibrated"
        else:
            forces_t = self.calibration.counts_to_taxel_forces(raw.counts, self.offset, raw.temp, self.temp_ref)
            source = "counts"
        valid = raw.valid & ~self.calibration.masked
        forces_t = np.where(valid[:, None], forces_t, 0.0)
        forces = self.calibration.taxel_to_sensor(forces_t)
        return XelaFrame(raw.seq, raw.time, arrival, raw.counts, forces_t, forces, valid,
                         source, self.tared, self.layout, raw.temp, raw.calibrated, raw.format, raw.keys,
                         raw.models, raw.hand)
