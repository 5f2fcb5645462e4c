"""CoP for many sensor modules at once (a whole hand) with one batched call per module type.

Modules with the same taxel count and pitch (the 11 phalanx patches, the 4 fingertips, the 3
palm patches of an Allegro hand) share one call of :func:`~copskin.tactile.cop.taxels_to_cop`
with their geometry stacked to ``(G, N, 3)``, so a whole-hand frame costs three calls instead
of eighteen. Results are returned in module order, ``(..., M, 3)``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import torch

from .cop import (DEFAULT_EPS, DEFAULT_ITERATIONS, DEFAULT_LAM, DEFAULT_SIGMA_PER_PITCH, METHODS,
                  CoPResult, _check_tensor, cop_to_taxels, taxels_to_cop)
from .geometry import SensorArray

__all__ = ["MultiCoPModel"]


class MultiCoPModel(torch.nn.Module):
    """The taxel↔CoP mapping of a list of arrays, batched by module type.

    Args:
        arrays: the modules, as a sequence or a name → array mapping (order is kept).
        sigma_per_pitch, eps, lam, method, normal_only, iterations: as in
            :class:`~copskin.tactile.cop.CoPModel`; ``σ_m = sigma_per_pitch · pitch_m``.

    ``taxels_to_cop`` takes a list (or mapping) of per-module forces ``(..., N_m, 3)`` in each
    module's sensor frame and returns a :class:`CoPResult` with ``(..., M, 3)`` fields.
    """

    def __init__(self, arrays: Sequence[SensorArray] | Mapping[str, SensorArray],
                 sigma_per_pitch: float = DEFAULT_SIGMA_PER_PITCH, eps: float = DEFAULT_EPS,
                 lam: float = DEFAULT_LAM, method: str = "paper", normal_only: bool = False,
                 iterations: int = DEFAULT_ITERATIONS):
        super().__init__()
        arrays = list(arrays.values()) if isinstance(arrays, Mapping) else list(arrays)
        if not arrays or not all(isinstance(a, SensorArray) for a in arrays):
            raise ValueError("arrays: expected a non-empty sequence of SensorArray")
        if not sigma_per_pitch > 0:
            raise ValueError(f"sigma_per_pitch: expected > 0, got {sigma_per_pitch}")
        if not eps >= 0 or not lam >= 0:
            raise ValueError(f"eps and lam: expected >= 0, got eps={eps}, lam={lam}")
        if method not in METHODS:
            raise ValueError(f"method: expected one of {METHODS}, got {method!r}")
        self.arrays = arrays
        self.names = [a.name for a in arrays]
        self.method, self.normal_only, self.iterations = method, bool(normal_only), int(iterations)
        self.eps, self.lam = float(eps), float(lam)
        groups: dict[tuple[int, float], list[int]] = {}
        for i, a in enumerate(arrays):
            groups.setdefault((a.num_taxels, a.pitch), []).append(i)
        self.groups = list(groups.items())
        for gi, ((_, pitch), idx) in enumerate(self.groups):
            self.register_buffer(f"pos{gi}", torch.stack([arrays[i].positions for i in idx]))
            self.register_buffer(f"nrm{gi}", torch.stack([arrays[i].normals for i in idx]))
            self.register_buffer(f"shp{gi}", torch.stack([arrays[i].shape_operators for i in idx]))
            self.register_buffer(f"sig{gi}", torch.full((len(idx),), sigma_per_pitch * pitch,
                                                        dtype=torch.float64))
        order = torch.tensor([i for _, idx in self.groups for i in idx])
        self.register_buffer("_inverse_order", torch.argsort(order))

    @property
    def num_modules(self) -> int:
        return len(self.arrays)

    def _as_list(self, x, what: str) -> list[torch.Tensor]:
        if isinstance(x, Mapping):
            missing = [n for n in self.names if n not in x]
            if missing:
                raise ValueError(f"{what}: missing modules {missing}")
            x = [x[n] for n in self.names]
        x = list(x)
        if len(x) != self.num_modules:
            raise ValueError(f"{what}: expected {self.num_modules} modules, got {len(x)}")
        return x

    def _geom(self, gi: int, like: torch.Tensor):
        return (getattr(self, f"pos{gi}").to(like), getattr(self, f"nrm{gi}").to(like),
                getattr(self, f"sig{gi}").to(like), getattr(self, f"shp{gi}").to(like))

    def taxels_to_cop(self, forces, valid=None) -> CoPResult:
        """CoP per module from per-module taxel forces; fields ``(..., M, 3)`` / ``(..., M)``."""
        forces = self._as_list(forces, "forces")
        valid = None if valid is None else self._as_list(valid, "valid")
        for a, f in zip(self.arrays, forces):
            _check_tensor(f"forces[{a.name}]", f, (a.num_taxels, 3))
        parts = []
        for gi, ((_, pitch), idx) in enumerate(self.groups):
            f = torch.stack([forces[i] for i in idx], -3)
            v = None if valid is None else torch.stack([valid[i] for i in idx], -2)
            pos, nrm, sig, shp = self._geom(gi, f)
            parts.append(taxels_to_cop(f, pos, nrm, sig, self.eps, self.lam, pitch, self.method,
                                       self.normal_only, v, self.iterations, shp))
        inv = self._inverse_order

        def cat(field):
            return torch.cat([getattr(p, field) for p in parts], -2 if field != "active" else -1)

        return CoPResult(force=cat("force").index_select(-2, inv), point=cat("point").index_select(-2, inv),
                         normal=cat("normal").index_select(-2, inv),
                         active=cat("active").index_select(-1, inv))

    forward = taxels_to_cop

    def cop_to_taxels(self, force: torch.Tensor, point: torch.Tensor) -> list[torch.Tensor]:
        """Per-module taxel forces ``[(..., N_m, 3)]`` from ``force, point (..., M, 3)``."""
        _check_tensor("force", force, (self.num_modules, 3))
        _check_tensor("point", point, (self.num_modules, 3))
        out: list[torch.Tensor | None] = [None] * self.num_modules
        for gi, ((_, pitch), idx) in enumerate(self.groups):
            sel = torch.tensor(idx, device=force.device)
            pos, nrm, sig, _ = self._geom(gi, force)
            taxels = cop_to_taxels(force.index_select(-2, sel), point.index_select(-2, sel),
                                   pos, nrm, sig, pitch)
            for j, i in enumerate(idx):
                out[i] = taxels[..., j, :, :]
        return out  # type: ignore[return-value]
