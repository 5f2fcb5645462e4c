"""A contact gate for real skins: no phantom contact from idle noise (hardware path only).

The paper's CoP estimator takes every taxel with ``‖f_i‖ > ε`` as active. On a real, noisy
skin two far-apart taxels of one module can cross ε on noise in the same frame; the point is
then their midpoint, where every spread weight is tiny, and the regularised solve turns the
noise into a phantom contact of up to ≈0.6 N (docs/cop.md). Contact in the physical sense is
one connected patch, and it persists over frames. The gate enforces both, per module, on the
sensor-frame taxel forces before the CoP:

1. **connected active set** — active taxels ``A = {i : ‖f_i‖ > ε}``; keep only the connected
   component of ``A`` (neighbours: :attr:`~copskin.tactile.geometry.SensorArray.neighbors`,
   taxels within 1.5 pitch) that holds the most loaded taxel; every other taxel is zeroed;
2. **hysteresis** on the component's load ``L = Σ_{i∈C} ‖f_i‖`` (N): a module that is off
   turns on when ``L ≥ on``, one that is on turns off when ``L < off`` (``off < on``); an off
   module reads all zeros (force 0, no contact).

Defaults: ``ε = 0.025 N`` (the CoP model's own), ``on = 0.06 N``, ``off = 0.03 N``. With
5 mN per-axis noise, ``‖f_i‖`` of one idle taxel exceeds ε with probability ≈ 1.5·10⁻⁵
(5σ); a component reaching 0.06 N needs one taxel at > 12σ or two *neighbouring* taxels above
ε together, so idle false contacts all but vanish (benchmarks/idle_contacts.py measures the
rate per module per minute), while any true press of ≥ 0.06 N normal force, which loads
``Σ w_i ≥ 1`` times its force over neighbouring taxels, passes. Presses between ``off`` and
``on`` are only kept once started — the price of the gate.

A noisier skin needs higher thresholds: :meth:`ContactGate.for_noise` scales them with the
measured per-axis noise ``σ`` (N; the tare window's standard deviation): ``ε = max(0.025,
5σ)``, ``on = max(0.06, 12σ)``, ``off = max(0.03, 6σ)`` — the defaults at ``σ = 5 mN``.

Stateful (the hysteresis): one :class:`ContactGate` per stream, :meth:`reset` between runs.
numpy only; ``(N, 3)`` arrays per module.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

__all__ = ["ContactGate", "DEFAULT_ON", "DEFAULT_OFF"]

DEFAULT_ON = 0.06  # N
DEFAULT_OFF = 0.03  # N


class ContactGate:
    """Connected active set + hysteresis (module docstring) for the given arrays."""

    def __init__(self, arrays: Sequence, eps: float = 0.025, on: float = DEFAULT_ON, off: float = DEFAULT_OFF):
        for name, v in (("eps", eps), ("on", on), ("off", off)):
            if not (v >= 0 and np.isfinite(v)):
                raise ValueError(f"{name}: expected a finite force >= 0 N, got {v!r}")
        if not off <= on:
            raise ValueError(f"off: expected off <= on ({on} N), got {off}")
        if not arrays:
            raise ValueError("arrays: expected at least one SensorArray")
        self.eps, self.on, self.off = float(eps), float(on), float(off)
        self.names = tuple(a.name for a in arrays)
        self._adj = []
        for a in arrays:
            n = a.num_taxels
            adj = np.eye(n, dtype=bool)
            for i, nb in enumerate(a.neighbors):
                adj[i, list(nb)] = True
            self._adj.append(adj | adj.T)
        self.state = np.zeros(len(arrays), dtype=bool)
        self.load = np.zeros(len(arrays))

    @classmethod
    def for_noise(cls, arrays: Sequence, sigma: float) -> "ContactGate":
        """Thresholds scaled with the per-axis noise ``sigma`` (N), see the module docstring."""
        if not (sigma >= 0 and np.isfinite(sigma)):
            raise ValueError(f"sigma: expected a finite noise level >= 0 N, got {sigma!r}")
        return cls(arrays, eps=max(0.025, 5 * sigma), on=max(DEFAULT_ON, 12 * sigma), off=max(DEFAULT_OFF, 6 * sigma))

    def reset(self) -> None:
        """Every module off (start of a run)."""
        self.state[:] = False
        self.load[:] = 0.0

    def component(self, m: int, forces: np.ndarray) -> np.ndarray:
        """``(N,)`` bool: the connected active component of module ``m`` holding its most
        loaded taxel (all False when no taxel is above ε)."""
        norm = np.linalg.norm(forces, axis=-1)
        active = norm > self.eps
        keep = np.zeros_like(active)
        if not active.any():
            return keep
        keep[int(np.argmax(np.where(active, norm, -1.0)))] = True
        adj = self._adj[m]
        while True:
            grown = adj[keep].any(axis=0) & active
            if np.array_equal(grown, keep):
                return keep
            keep = grown

    def __call__(self, module_forces: Sequence[np.ndarray]) -> list[np.ndarray]:
        """Gated copies of the modules' sensor-frame taxel forces ``[(N_m, 3)]`` (same order
        as the arrays); updates the hysteresis state."""
        if len(module_forces) != len(self.names):
            raise ValueError(f"module_forces: expected {len(self.names)} modules {self.names}, got {len(module_forces)}")
        out = []
        for m, f in enumerate(module_forces):
            f = np.asarray(f, dtype=np.float64)
            if f.shape != (self._adj[m].shape[0], 3):
                raise ValueError(f"module_forces[{m}] ({self.names[m]}): expected ({self._adj[m].shape[0]}, 3), "
                                 f"got {f.shape}")
            keep = self.component(m, f)
            load = float(np.linalg.norm(f[keep], axis=-1).sum())
            self.state[m] = load >= (self.off if self.state[m] else self.on)
            self.load[m] = load
            out.append(np.where(keep[:, None] & self.state[m], f, 0.0))
        return out
