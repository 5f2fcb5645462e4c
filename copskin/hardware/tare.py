"""Tare at rest: the per-taxel offset over a quiet window, refused when the hand is not at rest.

Over ``K`` consecutive frames (module order, counts ``c_k (T, 3)``):

    offset   = (1/K) Σ_k c_k                          (counts, the new zero of every taxel axis)
    spread   = max_k c_k − min_k c_k                  (counts, per taxel axis)
    noise    = sqrt((1/K) Σ_k c_k² − offset²)         (counts, per taxel axis: the idle std)
    temp_ref = (1/K) Σ_k temp_k                       (K, when every frame carried ``temp``)

The window is *quiet* when ``spread ≤ max_spread`` on every taxel axis that was present in
all ``K`` frames; otherwise :meth:`TareWindow.result` raises :class:`NotAtRest` naming the
worst taxel, and the caller keeps its previous offset. A steady load during the window is not
detected by the spread (a held object looks like rest): the tare must be taken with nothing
touching the skin. At the nominal 700 counts/N, the default ``max_spread`` of 150 counts is
≈ 0.2 N, far above the idle noise of a healthy taxel (a few counts) and below a light touch
that comes or goes during the window.
"""

from __future__ import annotations

import numpy as np

from .layout import Layout

__all__ = ["TareWindow", "NotAtRest", "DEFAULT_MAX_SPREAD", "describe_row"]

DEFAULT_MAX_SPREAD = 150.0  # counts


class NotAtRest(ValueError):
    """A tare window whose per-taxel spread exceeded the threshold (the hand moved or was touched)."""

    def __init__(self, message: str, spread: np.ndarray):
        super().__init__(message)
        self.spread = spread


def describe_row(layout: Layout, row: int) -> str:
    """``"index_tip/12"``: the module and taxel index of module-order row ``row``."""
    for name, off, n in zip(layout.names, layout.offsets, layout.counts):
        if off <= row < off + n:
            return f"{name}/{row - off}"
    raise ValueError(f"row: {row} outside 0..{layout.num_taxels - 1}")


class TareWindow:
    """Accumulates ``frames`` frames of counts (see the module docstring)."""

    def __init__(self, layout: Layout, frames: int, max_spread: float | None = DEFAULT_MAX_SPREAD):
        if not (isinstance(frames, int) and frames >= 1):
            raise ValueError(f"frames: expected an integer >= 1, got {frames!r}")
        if max_spread is not None and not (max_spread > 0 and np.isfinite(max_spread)):
            raise ValueError(f"max_spread: expected a positive number of counts or None, got {max_spread!r}")
        T = layout.num_taxels
        self.layout, self.frames, self.max_spread = layout, frames, max_spread
        self.n = 0
        self._sum = np.zeros((T, 3))
        self._sumsq = np.zeros((T, 3))
        self._min = np.full((T, 3), np.inf)
        self._max = np.full((T, 3), -np.inf)
        self._valid = np.ones(T, dtype=bool)
        self._temp_sum, self._temp_n = np.zeros(T), 0

    @property
    def done(self) -> bool:
        return self.n >= self.frames

    def add(self, counts: np.ndarray, valid: np.ndarray, temp: np.ndarray | None = None) -> None:
        """One frame: ``counts (T, 3)``, ``valid (T,)`` bool, ``temp (T,)`` K or None."""
        c = np.asarray(counts, dtype=np.float64)
        self._sum += c
        self._sumsq += c * c
        np.minimum(self._min, c, out=self._min)
        np.maximum(self._max, c, out=self._max)
        self._valid &= np.asarray(valid, dtype=bool)
        if temp is not None:
            self._temp_sum += temp
            self._temp_n += 1
        self.n += 1

    @property
    def spread(self) -> np.ndarray:
        """``(T, 3)`` max − min counts so far (0 on taxels not present in every frame)."""
        s = self._max - self._min
        return np.where(self._valid[:, None] & np.isfinite(s), s, 0.0)

    @property
    def noise(self) -> np.ndarray:
        """``(T, 3)`` standard deviation of the counts so far (0 on taxels not always present)."""
        if self.n == 0:
            return np.zeros_like(self._sum)
        mean = self._sum / self.n
        sd = np.sqrt(np.maximum(self._sumsq / self.n - mean * mean, 0.0))
        return np.where(self._valid[:, None], sd, 0.0)

    def result(self, previous: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """``(offset (T, 3), temp_ref (T,) or None)``; taxels absent from any frame keep
        ``previous``. Raises :class:`NotAtRest` when the window was not quiet."""
        if self.n == 0:
            raise ValueError("result: no frames in the tare window")
        spread = self.spread
        if self.max_spread is not None and spread.max() > self.max_spread:
            row, axis = np.unravel_index(int(np.argmax(spread)), spread.shape)
            over = int(np.count_nonzero(spread.max(axis=1) > self.max_spread))
            raise NotAtRest(f"not at rest: taxel {describe_row(self.layout, int(row))} axis {'xyz'[axis]} moved "
                            f"{spread[row, axis]:.0f} counts over {self.n} frames (max_spread "
                            f"{self.max_spread:g}); {over} taxels over the limit. Keep the hand still and "
                            "untouched, then tare again", spread)
        offset = np.where(self._valid[:, None], self._sum / self.n, previous)
        temp_ref = self._temp_sum / self._temp_n if self._temp_n == self.n else None
        return offset, temp_ref
