"""Recorded policy latents: the container the probing and cluster analyses read.

A :class:`LatentSet` holds ``N`` trajectories of ``T`` control steps:

* ``latents (N, T, H)`` — the recurrent state after each step (e.g. the 256-D GRU state);
* ``states (N, T, S)`` — the task quantities to decode, named by ``state_names``
  (for ball balancing ``ball_x, ball_y, ball_vx, ball_vy`` in the plate frame, m and m/s);
* ``alive (N, T)`` — False after a trajectory ended (its later steps are padding);
* ``labels (N,)`` — a per-trajectory task variable (for example the ball mass in kg);
* ``dt`` — the control period (s).

Saved as one ``.npz`` written atomically (temporary file, then rename).
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = ["LatentSet"]


@dataclass
class LatentSet:
    latents: np.ndarray
    states: np.ndarray
    state_names: tuple[str, ...]
    dt: float
    alive: np.ndarray | None = None
    labels: np.ndarray | None = None
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        self.latents = np.asarray(self.latents, dtype=np.float32)
        self.states = np.asarray(self.states, dtype=np.float64)
        if self.latents.ndim != 3:
            raise ValueError(f"latents: expected shape (N, T, H), got {self.latents.shape}")
        n, t, _ = self.latents.shape
        if self.states.shape[:2] != (n, t) or self.states.ndim != 3:
            raise ValueError(f"states: expected shape ({n}, {t}, S), got {self.states.shape}")
        self.state_names = tuple(self.state_names)
        if len(self.state_names) != self.states.shape[2]:
            raise ValueError(f"state_names: expected {self.states.shape[2]} names, got {len(self.state_names)}")
        self.alive = np.ones((n, t), bool) if self.alive is None else np.asarray(self.alive, bool)
        if self.alive.shape != (n, t):
            raise ValueError(f"alive: expected shape ({n}, {t}), got {self.alive.shape}")
        if self.labels is not None:
            self.labels = np.asarray(self.labels)
            if self.labels.shape != (n,):
                raise ValueError(f"labels: expected shape ({n},), got {self.labels.shape}")
        if not self.dt > 0:
            raise ValueError(f"dt: expected a positive control period in s, got {self.dt}")
        for name, arr in (("latents", self.latents), ("states", self.states)):
            if not np.all(np.isfinite(arr[self.alive])):
                raise ValueError(f"{name}: contains NaN or Inf at alive steps")

    @property
    def num_trajectories(self) -> int:
        return int(self.latents.shape[0])

    def select(self, idx) -> "LatentSet":
        """The trajectories ``idx`` (indices or a boolean mask) as a new set."""
        return LatentSet(self.latents[idx], self.states[idx], self.state_names, self.dt,
                         self.alive[idx], None if self.labels is None else self.labels[idx], dict(self.meta))

    def save(self, path: str | os.PathLike) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp.npz", dir=path.parent)
        os.close(fd)
        try:
            extra = {} if self.labels is None else {"labels": self.labels}
            np.savez_compressed(tmp, latents=self.latents, states=self.states, alive=self.alive,
                                state_names=np.array(self.state_names), dt=np.array(self.dt),
                                meta=np.array(repr(self.meta)), **extra)
            os.replace(tmp, path)
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)
        return path

    @classmethod
    def load(cls, path: str | os.PathLike) -> "LatentSet":
        with np.load(path, allow_pickle=False) as z:
            return cls(z["latents"], z["states"], tuple(str(s) for s in z["state_names"]), float(z["dt"]),
                       z["alive"], z["labels"] if "labels" in z else None, {"source": str(path)})
