"""Recorded policy latents: the container the probing and cluster analyses read.

A :class:`LatentSet` holds ``N`` trajectories of ``T`` control steps:

* ``latents (N, T, H)`` — the recurrent state after each step (e.g. the 256-D GRU state);
* ``states (N, T, S)`` — the task quantities to decode, named by ``state_names``
  (for ball balancing ``ball_x, ball_y, ball_vx, ball_vy`` in the plate frame, m and m/s);
* ``alive (N, T)`` — False after a trajectory ended (its later steps are padding);
* ``labels (N,)`` — a per-trajectory task variable (for example the ball mass in kg);
* ``dt`` — the control period (s);
* ``variables`` — optional per-trajectory task variables ``{name: (N,)}`` (ball mass, frictions,
  whether the trajectory ended by a fall ...);
* ``critic_latents (N, T, H_c)`` — optional, the critic's recurrent state at the same steps;
* ``meta`` — a JSON-serialisable dict (how the set was collected).

Steps after a trajectory's end (``alive`` False) are padding: :mod:`.collect` writes zeros
there and every analysis reads only alive steps. Saved as one ``.npz`` written atomically
(temporary file, then rename).
"""

from __future__ import annotations

import json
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
    variables: dict = field(default_factory=dict)
    critic_latents: np.ndarray | None = None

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
        self.variables = {str(k): np.asarray(v, np.float64) for k, v in dict(self.variables).items()}
        for k, v in self.variables.items():
            if v.shape != (n,):
                raise ValueError(f"variables[{k!r}]: expected shape ({n},), got {v.shape}")
        if self.critic_latents is not None:
            self.critic_latents = np.asarray(self.critic_latents, dtype=np.float32)
            if self.critic_latents.ndim != 3 or self.critic_latents.shape[:2] != (n, t):
                raise ValueError(f"critic_latents: expected shape ({n}, {t}, H_c), got {self.critic_latents.shape}")
        if not self.dt > 0:
            raise ValueError(f"dt: expected a positive control period in s, got {self.dt}")
        arrays = [("latents", self.latents), ("states", self.states)]
        if self.critic_latents is not None:
            arrays.append(("critic_latents", self.critic_latents))
        for name, arr in arrays:
            if not np.all(np.isfinite(arr[self.alive])):
                raise ValueError(f"{name}: contains NaN or Inf at alive steps")

    @property
    def num_trajectories(self) -> int:
        return int(self.latents.shape[0])

    @property
    def steps(self) -> np.ndarray:
        """``(N,)`` alive steps per trajectory."""
        return self.alive.sum(1)

    def select(self, idx) -> "LatentSet":
        """The trajectories ``idx`` (indices or a boolean mask) as a new set."""
        return LatentSet(self.latents[idx], self.states[idx], self.state_names, self.dt,
                         self.alive[idx], None if self.labels is None else self.labels[idx], dict(self.meta),
                         {k: v[idx] for k, v in self.variables.items()},
                         None if self.critic_latents is None else self.critic_latents[idx])

    @classmethod
    def concatenate(cls, sets: list["LatentSet"]) -> "LatentSet":
        """The trajectories of ``sets`` (same ``T``, ``H``, state names and ``dt``) as one set;
        the meta of the first; variables those every set has."""
        if not sets:
            raise ValueError("sets: expected at least one LatentSet")
        first = sets[0]
        for s in sets[1:]:
            if s.state_names != first.state_names or s.dt != first.dt or s.latents.shape[1:] != first.latents.shape[1:]:
                raise ValueError("sets: expected the same state names, dt and (T, H) in every set")
        labels = None if any(s.labels is None for s in sets) else np.concatenate([s.labels for s in sets])
        names = [k for k in first.variables if all(k in s.variables for s in sets)]
        critic = (None if any(s.critic_latents is None for s in sets)
                  else np.concatenate([s.critic_latents for s in sets]))
        return cls(np.concatenate([s.latents for s in sets]), np.concatenate([s.states for s in sets]),
                   first.state_names, first.dt, np.concatenate([s.alive for s in sets]), labels, dict(first.meta),
                   {k: np.concatenate([s.variables[k] for s in sets]) for k in names}, critic)

    def save(self, path: str | os.PathLike) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp.npz", dir=path.parent)
        os.close(fd)
        try:
            extra = {} if self.labels is None else {"labels": self.labels}
            if self.critic_latents is not None:
                extra["critic_latents"] = self.critic_latents
            extra.update({f"var/{k}": v for k, v in self.variables.items()})
            np.savez_compressed(tmp, latents=self.latents, states=self.states, alive=self.alive,
                                state_names=np.array(self.state_names), dt=np.array(self.dt),
                                meta=np.array(json.dumps(self.meta, default=str)), **extra)
            os.replace(tmp, path)
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)
        return path

    @classmethod
    def load(cls, path: str | os.PathLike) -> "LatentSet":
        with np.load(path, allow_pickle=False) as z:
            try:
                meta = json.loads(str(z["meta"])) if "meta" in z else {}
            except json.JSONDecodeError:  # sets saved before meta was JSON
                meta = {}
            meta = meta if isinstance(meta, dict) else {}
            meta["source"] = str(path)
            variables = {k[4:]: z[k] for k in z.files if k.startswith("var/")}
            return cls(z["latents"], z["states"], tuple(str(s) for s in z["state_names"]), float(z["dt"]),
                       z["alive"], z["labels"] if "labels" in z else None, meta, variables,
                       z["critic_latents"] if "critic_latents" in z else None)
