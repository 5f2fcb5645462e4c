"""Taxel-array geometry: where the taxels of one sensor module sit and how they face.

A :class:`SensorArray` describes one sensor module in its own sensor frame ``S`` (metres):

* ``positions`` ``(N, 3)``: taxel origins ``p_i``;
* ``normals`` ``(N, 3)``: *inward* unit surface normals ``n_i`` (a press on the skin has
  ``f · n_i > 0``, since forces are those acting on the robot link);
* ``rotations`` ``(N, 3, 3)``: nominal taxel-frame orientations ``R_i`` (columns are the taxel
  axes expressed in ``S``, so ``f_S = R_i f_T``). By convention the taxel ``z`` axis is the
  *outward* normal, ``R_i[:, 2] = -n_i``, as the vendor's taxels report pressure on ``z``;
* ``pitch``: the typical centre-to-centre taxel distance (m), which sets the default spread
  ``sigma`` of the CoP model;
* ``neighbors``: for each taxel the indices of the taxels within ``1.5 · pitch``.

Any taxel array can be described by a YAML file (see :meth:`SensorArray.to_yaml`) so that
users with other skins need no code. Geometry is stored in float64; the CoP model casts it to
the dtype and device of the forces it is given.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
import yaml

from copskin.io.files import atomic_write_text  # re-exported: its home is copskin.io.files

from .surface import project_to_surface

__all__ = ["SensorArray", "atomic_write_text"]

_NEIGHBOR_RADIUS = 1.5  # in pitches


def _as_array(value: Any, shape_tail: tuple[int, ...], what: str) -> np.ndarray:
    arr = np.asarray(value.detach().cpu().numpy() if isinstance(value, torch.Tensor) else value,
                     dtype=np.float64)
    if arr.ndim != 1 + len(shape_tail) or arr.shape[1:] != shape_tail:
        tail = ", ".join(str(s) for s in shape_tail)
        raise ValueError(f"SensorArray {what}: expected shape (N, {tail}), got {tuple(arr.shape)}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"SensorArray {what}: contains NaN or Inf")
    return arr


def _neighbors_from_positions(pos: np.ndarray, pitch: float) -> tuple[tuple[int, ...], ...]:
    d = np.linalg.norm(pos[:, None, :] - pos[None, :, :], axis=-1)
    out = []
    for i in range(len(pos)):
        nb = np.nonzero((d[i] <= _NEIGHBOR_RADIUS * pitch) & (np.arange(len(pos)) != i))[0]
        out.append(tuple(int(j) for j in nb))
    return tuple(out)


def median_nearest_distance(positions: np.ndarray) -> float:
    """Median over taxels of the distance to the nearest other taxel (m)."""
    pos = np.asarray(positions, dtype=np.float64)
    d = np.linalg.norm(pos[:, None, :] - pos[None, :, :], axis=-1)
    np.fill_diagonal(d, np.inf)
    return float(np.median(d.min(axis=1)))


@dataclass(frozen=True, eq=False)
class SensorArray:
    """Geometry of one taxel array in its sensor frame ``S`` (SI units, see module docstring).

    Args:
        name: canonical module name (``"index_tip"``, ``"palm_1"``, ...).
        module_id: the vendor's module id (``"13"`` for the index tip), ``""`` if none.
        model: the vendor's module model (``"uSCuAH"``, ``"uSPa44"``, ``"uSPa46"``) or free text.
        positions: ``(N, 3)`` taxel origins (m).
        normals: ``(N, 3)`` inward unit normals; renormalised, must not be zero.
        rotations: ``(N, 3, 3)`` taxel→sensor rotations; must be proper rotations (1e-6).
        pitch: typical taxel spacing (m); default: median nearest-neighbour distance.
        neighbors: per-taxel neighbour indices; default: taxels within 1.5 pitch.
        grid: optional display layout, rows of taxel indices with ``-1`` for empty cells.
    """

    name: str
    module_id: str
    model: str
    positions_np: np.ndarray
    normals_np: np.ndarray
    rotations_np: np.ndarray
    pitch: float
    neighbors: tuple[tuple[int, ...], ...]
    grid: tuple[tuple[int, ...], ...] | None = None
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    # construction -------------------------------------------------------------------------
    @classmethod
    def create(
        cls,
        name: str,
        positions: Any,
        normals: Any,
        rotations: Any,
        *,
        module_id: str = "",
        model: str = "",
        pitch: float | None = None,
        neighbors: Any = None,
        grid: Any = None,
    ) -> "SensorArray":
        pos = _as_array(positions, (3,), "positions")
        n = len(pos)
        if n == 0:
            raise ValueError("SensorArray positions: expected at least one taxel, got 0")
        nrm = _as_array(normals, (3,), "normals")
        rot = _as_array(rotations, (3, 3), "rotations")
        for what, arr in (("normals", nrm), ("rotations", rot)):
            if len(arr) != n:
                raise ValueError(f"SensorArray {what}: expected {n} rows (one per taxel), got {len(arr)}")
        lengths = np.linalg.norm(nrm, axis=-1)
        if np.any(lengths < 1e-9):
            raise ValueError(f"SensorArray normals: taxel {int(np.argmin(lengths))} has a zero normal")
        nrm = nrm / lengths[:, None]
        orth = np.abs(np.einsum("nji,njk->nik", rot, rot) - np.eye(3)).max(axis=(1, 2))
        det = np.linalg.det(rot)
        bad = np.nonzero((orth > 1e-6) | (np.abs(det - 1.0) > 1e-6))[0]
        if len(bad):
            raise ValueError(
                f"SensorArray rotations: taxel {int(bad[0])} is not a proper rotation "
                f"(|RᵀR − I| = {orth[bad[0]]:.2e}, det = {det[bad[0]]:.4f})")
        if pitch is None:
            pitch = median_nearest_distance(pos) if n > 1 else 1e-3
        pitch = float(pitch)
        if not (pitch > 0 and math.isfinite(pitch)):
            raise ValueError(f"SensorArray pitch: expected a positive finite length in metres, got {pitch}")
        if neighbors is None:
            nb = _neighbors_from_positions(pos, pitch)
        else:
            nb = tuple(tuple(int(j) for j in row) for row in neighbors)
            if len(nb) != n or any(not 0 <= j < n for row in nb for j in row):
                raise ValueError(f"SensorArray neighbors: expected {n} rows of indices in [0, {n})")
        g = None
        if grid is not None:
            g = tuple(tuple(int(j) for j in row) for row in grid)
            seen = sorted(j for row in g for j in row if j >= 0)
            if seen != list(range(n)):
                raise ValueError(f"SensorArray grid: must hold each taxel index 0..{n - 1} exactly once")
        for arr in (pos, nrm, rot):
            arr.setflags(write=False)
        return cls(name=str(name), module_id=str(module_id), model=str(model), positions_np=pos,
                   normals_np=nrm, rotations_np=rot, pitch=pitch, neighbors=nb, grid=g)

    # tensors -----------------------------------------------------------------------------
    @property
    def num_taxels(self) -> int:
        return int(self.positions_np.shape[0])

    def _tensor(self, key: str, arr: np.ndarray) -> torch.Tensor:
        if key not in self._cache:
            self._cache[key] = torch.from_numpy(arr.copy())
        return self._cache[key]

    @property
    def positions(self) -> torch.Tensor:
        """``(N, 3)`` float64 taxel positions in ``S`` (m)."""
        return self._tensor("positions", self.positions_np)

    @property
    def normals(self) -> torch.Tensor:
        """``(N, 3)`` float64 inward unit normals in ``S``."""
        return self._tensor("normals", self.normals_np)

    @property
    def rotations(self) -> torch.Tensor:
        """``(N, 3, 3)`` float64 nominal rotations taxel frame → ``S``."""
        return self._tensor("rotations", self.rotations_np)

    @property
    def shape_operators(self) -> torch.Tensor:
        """``(N, 3, 3)`` float64 per-taxel curvature of the taxel surface (see
        :func:`fit_shape_operators`); zero for a flat array."""
        if "shape_np" not in self._cache:
            self._cache["shape_np"] = fit_shape_operators(self.positions_np, self.normals_np,
                                                          self.pitch)
        return self._tensor("shape", self._cache["shape_np"])

    def surface(self, dtype: torch.dtype, device: torch.device | str | None = None):
        """``(positions, normals, shape_operators)`` as tensors of ``dtype`` on ``device``."""
        key = ("surface", dtype, str(device))
        if key not in self._cache:
            self._cache[key] = (*self.geometry(dtype, device),
                                self.shape_operators.to(dtype=dtype, device=device))
        return self._cache[key]

    def geometry(self, dtype: torch.dtype, device: torch.device | str | None = None):
        """``(positions, normals)`` as tensors of ``dtype`` on ``device`` (cached)."""
        key = ("geom", dtype, str(device))
        if key not in self._cache:
            self._cache[key] = (self.positions.to(dtype=dtype, device=device),
                                self.normals.to(dtype=dtype, device=device))
        return self._cache[key]

    def with_rotations(self, rotations: Any) -> "SensorArray":
        """A copy with other taxel rotations (for example calibrated ones)."""
        return SensorArray.create(self.name, self.positions_np, self.normals_np, rotations,
                                  module_id=self.module_id, model=self.model, pitch=self.pitch,
                                  neighbors=self.neighbors, grid=self.grid)

    def transformed(self, rotation: Any, translation: Any = (0.0, 0.0, 0.0)) -> "SensorArray":
        """The same array seen from another frame: ``p' = R p + t``, ``n' = R n``, ``R_i' = R R_i``."""
        R = np.asarray(rotation, dtype=np.float64).reshape(3, 3)
        t = np.asarray(translation, dtype=np.float64).reshape(3)
        return SensorArray.create(self.name, self.positions_np @ R.T + t, self.normals_np @ R.T,
                                  np.einsum("ij,njk->nik", R, self.rotations_np),
                                  module_id=self.module_id, model=self.model, pitch=self.pitch,
                                  neighbors=self.neighbors, grid=self.grid)

    # surface helpers ---------------------------------------------------------------------
    def project_to_surface(self, points: torch.Tensor, iterations: int = 3) -> torch.Tensor:
        """Project points ``(..., 3)`` onto the taxel surface (a blend of per-taxel quadric
        patches, see :func:`copskin.tactile.surface.project_to_surface`). Differentiable."""
        pos, nrm, shape = self.surface(points.dtype, points.device)
        return project_to_surface(points, pos, nrm, self.pitch, shape, iterations=iterations)

    def sample_surface(self, num: int, generator: torch.Generator | None = None,
                       dtype: torch.dtype = torch.float64, margin: float = 0.0) -> torch.Tensor:
        """``num`` random points ``(num, 3)`` on the taxel surface, inside the taxel area.

        A point is a random convex combination of a random taxel and its neighbours
        (Dirichlet(1) weights), projected onto the surface; ``margin`` (in pitches, ≥ 0)
        shrinks the combination toward the chosen taxel's neighbourhood centre.
        """
        if num <= 0:
            raise ValueError(f"sample_surface num: expected a positive count, got {num}")
        pos = self.positions.to(dtype)
        n = self.num_taxels
        idx = torch.randint(0, n, (num,), generator=generator)
        out = torch.empty(num, 3, dtype=dtype)
        for k in range(num):
            i = int(idx[k])
            members = [i, *self.neighbors[i]]
            w = -torch.log(torch.rand(len(members), generator=generator, dtype=dtype).clamp_min(1e-12))
            w = w / w.sum()
            out[k] = (w[:, None] * pos[members]).sum(0)
        return self.project_to_surface(out)

    # YAML --------------------------------------------------------------------------------
    def to_dict(self) -> dict:
        d = {
            "name": self.name,
            "module_id": self.module_id,
            "model": self.model,
            "units": "m",
            "pitch": self.pitch,
            "taxels": [
                {
                    "position": [float(v) for v in self.positions_np[i]],
                    "normal": [float(v) for v in self.normals_np[i]],
                    "rotation": [[float(v) for v in row] for row in self.rotations_np[i]],
                    "neighbors": list(self.neighbors[i]),
                }
                for i in range(self.num_taxels)
            ],
        }
        if self.grid is not None:
            d["grid"] = [list(row) for row in self.grid]
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "SensorArray":
        if not isinstance(d, dict) or "taxels" not in d or "name" not in d:
            raise ValueError("SensorArray: expected a mapping with keys 'name' and 'taxels'")
        if d.get("units", "m") != "m":
            raise ValueError(f"SensorArray units: expected 'm', got {d.get('units')!r}")
        tax = d["taxels"]
        if not isinstance(tax, list) or not tax:
            raise ValueError("SensorArray taxels: expected a non-empty list")
        for i, t in enumerate(tax):
            for key in ("position", "normal"):
                if key not in t:
                    raise ValueError(f"SensorArray taxels[{i}]: missing '{key}'")
        pos = [t["position"] for t in tax]
        nrm = [t["normal"] for t in tax]
        rot = [t["rotation"] if "rotation" in t else _frame_from_normal(np.asarray(t["normal"], float))
               for t in tax]
        nb = [t["neighbors"] for t in tax] if all("neighbors" in t for t in tax) else None
        return cls.create(d["name"], pos, nrm, rot, module_id=str(d.get("module_id", "")),
                          model=str(d.get("model", "")), pitch=d.get("pitch"), neighbors=nb,
                          grid=d.get("grid"))

    def to_yaml(self, path: str | os.PathLike | None = None) -> str:
        """Serialise to YAML (written atomically to ``path`` if given); returns the text."""
        text = yaml.safe_dump(self.to_dict(), sort_keys=False, default_flow_style=None)
        if path is not None:
            atomic_write_text(path, text)
        return text

    @classmethod
    def from_yaml(cls, path_or_text: str | os.PathLike) -> "SensorArray":
        """Load from a YAML file path or a YAML string (see :meth:`to_dict` for the schema)."""
        p = Path(path_or_text) if not (isinstance(path_or_text, str) and "\n" in path_or_text) else None
        text = p.read_text() if p is not None else str(path_or_text)
        return cls.from_dict(yaml.safe_load(text))


def fit_shape_operators(positions: np.ndarray, normals: np.ndarray, pitch: float,
                        radius: float = 2.0) -> np.ndarray:
    """Per-taxel second fundamental form of the taxel surface, as ``(N, 3, 3)`` matrices ``K_i``.

    Around taxel ``i`` the surface is modelled as the quadric patch
    ``n_i·(x − p_i) = ½ (x − p_i)ᵀ K_i (x − p_i)`` with ``K_i = T_i II_i T_iᵀ`` (``T_i`` an
    orthonormal tangent basis, ``K_i n_i = 0``). ``II_i`` (2×2 symmetric) is the least-squares
    fit of ``n_i·(p_j − p_i) = ½ t_jᵀ II_i t_j`` over the taxels ``j`` within ``radius`` pitches
    (``t_j = T_iᵀ(p_j − p_i)``), with a small ridge so that sparse neighbourhoods stay
    well-posed. Inward normals make ``II_i`` positive for a convex pad; a flat array gives
    ``K_i = 0`` exactly.
    """
    pos = np.asarray(positions, dtype=np.float64)
    nrm = np.asarray(normals, dtype=np.float64)
    out = np.zeros((len(pos), 3, 3))
    dist = np.linalg.norm(pos[:, None] - pos[None], axis=-1)
    for i in range(len(pos)):
        nb = np.nonzero((dist[i] <= radius * pitch) & (dist[i] > 0))[0]
        if len(nb) == 0:
            continue
        frame = _frame_from_normal(nrm[i])
        T = frame[:, :2]
        rel = pos[list(nb)] - pos[i]
        t = rel @ T
        h = rel @ nrm[i]
        if np.max(np.abs(h)) < 1e-12:
            continue
        X = 0.5 * np.stack([t[:, 0] ** 2, 2.0 * t[:, 0] * t[:, 1], t[:, 1] ** 2], -1)
        scale = float(np.mean(np.sum(t * t, -1))) ** 2
        coef = np.linalg.solve(X.T @ X + 1e-6 * scale * np.eye(3), X.T @ h)
        II = np.array([[coef[0], coef[1]], [coef[1], coef[2]]])
        out[i] = T @ II @ T.T
    return out


def _frame_from_normal(normal: np.ndarray) -> np.ndarray:
    """A rotation whose z axis is the outward normal ``-normal`` (x axis chosen stably)."""
    z = -normal / np.linalg.norm(normal)
    ref = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = ref - z * (ref @ z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=1)


def frame_from_normal(normal: Any) -> np.ndarray:
    """Public form of the default taxel frame for a given inward normal ``(3,)``."""
    return _frame_from_normal(np.asarray(normal, dtype=np.float64))
