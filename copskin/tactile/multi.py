"""CoP for many sensor modules at once (a whole hand) in one or a few batched calls.

Modules with the same taxel count and pitch (the 11 phalanx patches, the 4 fingertips, the 3
palm patches of an Allegro hand) share one call of :func:`~copskin.tactile.cop.taxels_to_cop`
with their geometry stacked to ``(G, N, 3)`` (``grouping="type"``: three calls instead of
eighteen), or all modules share one call, padded to the largest taxel count
(``grouping="pad"``: the fastest single frame). Results are in module order, ``(..., M, 3)``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import torch

from .cop import (DEFAULT_EPS, DEFAULT_ITERATIONS, DEFAULT_LAM, DEFAULT_SIGMA_PER_PITCH, METHODS,
                  CoPResult, _check_tensor, cop_to_taxels, taxels_to_cop)

from .geometry import SensorArray

__all__ = ["MultiCoPModel"]

_FAR = 1e3  # m: where padding taxels sit, so that every spread weight of theirs is 0
PAD_MAX_FRAMES = 64  # "auto" grouping pads all modules into one call up to this many frames


def _check_finite(name: str, stacked: torch.Tensor, names: list[str]) -> None:
    """One reduction for a whole group; on failure, name the offending module."""
    if stacked.numel() and not bool(torch.isfinite(stacked.sum())):
        for j, module in enumerate(names):
            if not bool(torch.isfinite(stacked[..., j, :, :]).all()):
                raise ValueError(f"{name}[{module}]: contains NaN or Inf")


class MultiCoPModel(torch.nn.Module):
    """The taxel↔CoP mapping of a list of arrays, batched by module type.

    Args:
        arrays: the modules, as a sequence or a name → array mapping (order is kept).
        sigma_per_pitch, eps, lam, method, normal_only, iterations: as in
            :class:`~copskin.tactile.cop.CoPModel`; ``σ_m = sigma_per_pitch · pitch_m``.
        grouping: ``"type"`` — one call per module type (no wasted work; best for large
            batches); ``"pad"`` — one call for all modules, each padded to the largest taxel
            count with taxels that can never be active (zero normal and force, 1 km away, so
            every weight of theirs is exactly 0: same numbers, a third of the calls; best for
            the latency of one frame); ``"auto"`` pads up to 64 frames.

    ``taxels_to_cop`` takes a list (or mapping) of per-module forces ``(..., N_m, 3)`` in each
    module's sensor frame and returns a :class:`CoPResult` with ``(..., M, 3)`` fields.
    """

    def __init__(self, arrays: Sequence[SensorArray] | Mapping[str, SensorArray],
                 sigma_per_pitch: float = DEFAULT_SIGMA_PER_PITCH, eps: float = DEFAULT_EPS,
                 lam: float = DEFAULT_LAM, method: str = "paper", normal_only: bool = False,
                 iterations: int = DEFAULT_ITERATIONS, grouping: str = "auto"):
        super().__init__()
        if grouping not in ("auto", "type", "pad"):
            raise ValueError(f"grouping: expected 'auto', 'type' or 'pad', got {grouping!r}")
        self.grouping = grouping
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
        n_max = max(a.num_taxels for a in arrays)
        self.n_max = n_max
        pad_pos = torch.full((len(arrays), n_max, 3), _FAR, dtype=torch.float64)
        pad_nrm = torch.zeros(len(arrays), n_max, 3, dtype=torch.float64)
        pad_shp = torch.zeros(len(arrays), n_max, 3, 3, dtype=torch.float64)
        slots = []
        for i, a in enumerate(arrays):
            pad_pos[i, :a.num_taxels] = a.positions
            pad_nrm[i, :a.num_taxels] = a.normals
            pad_shp[i, :a.num_taxels] = a.shape_operators
            slots.extend(i * n_max + k for k in range(a.num_taxels))
        self.register_buffer("posP", pad_pos)
        self.register_buffer("nrmP", pad_nrm)
        self.register_buffer("shpP", pad_shp)
        self.register_buffer("sigP", torch.tensor([sigma_per_pitch * a.pitch for a in arrays],
                                                  dtype=torch.float64))
        self.register_buffer("pitchP", torch.tensor([a.pitch for a in arrays], dtype=torch.float64))
        self.register_buffer("_slots", torch.tensor(slots))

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

    def _geom(self, gi, like: torch.Tensor):
        """Group ``gi``'s geometry (``"P"``: the padded set) in ``like``'s dtype and device,
        converted once and cached."""
        key = (gi, like.dtype, like.device)
        cache = self.__dict__.setdefault("_geom_cache", {})
        if key not in cache:
            cache[key] = tuple(getattr(self, f"{k}{gi}").to(like) for k in ("pos", "nrm", "sig", "shp"))
        return cache[key]

    def _padded(self, parts: list[torch.Tensor], fill, vector: bool) -> torch.Tensor:
        """Per-module ``(..., N_m[, 3])`` → ``(..., M, N_max[, 3])``, padding with ``fill``."""
        flat = torch.cat(parts, -2 if vector else -1)
        lead = flat.shape[:-2] if vector else flat.shape[:-1]
        tail = (3,) if vector else ()
        out = flat.new_full((*lead, self.num_modules * self.n_max, *tail), fill)
        out.index_copy_(len(lead), self._slots, flat)
        return out.reshape(*lead, self.num_modules, self.n_max, *tail)

    def taxels_to_cop(self, forces, valid=None) -> CoPResult:
        """CoP per module from per-module taxel forces; fields ``(..., M, 3)`` / ``(..., M)``."""
        forces = self._as_list(forces, "forces")
        valid = None if valid is None else self._as_list(valid, "valid")
        for a, f in zip(self.arrays, forces):
            _check_tensor(f"forces[{a.name}]", f, (a.num_taxels, 3), finite=False)
        batch = forces[0].shape[:-2]
        for a, f in zip(self.arrays, forces):
            if f.shape[:-2] != batch:
                raise ValueError(f"forces[{a.name}]: batch shape {tuple(f.shape[:-2])} differs from "
                                 f"{tuple(batch)} of forces[{self.names[0]}]")
        if valid is not None:
            valid = [v.expand(*batch, a.num_taxels) for a, v in zip(self.arrays, valid)]
        frames = forces[0][..., 0, 0].numel()
        if self.grouping == "pad" or (self.grouping == "auto" and frames <= PAD_MAX_FRAMES):
            f = self._padded(forces, 0.0, vector=True)
            _check_finite("forces", f, self.names)
            v = None if valid is None else self._padded(valid, False, vector=False)
            pos, nrm, sig, shp = self._geom("P", f)
            return taxels_to_cop(f, pos, nrm, sig, self.eps, self.lam, self.pitchP.to(f), self.method,
                                 self.normal_only, v, self.iterations, shp)
        parts = []
        for gi, ((_, pitch), idx) in enumerate(self.groups):
            f = torch.stack([forces[i] for i in idx], -3)
            _check_finite("forces", f, [self.names[i] for i in idx])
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
