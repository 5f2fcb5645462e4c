"""Collision pads of the XELA modules, in each module's own frame ``S`` (metres).

A pad's outer surface coincides with the module's taxel surface, so the simulator's contact
points lie where the hardware's CoP points lie:

* ``patch4x4`` (phalanx, 16 taxels): one box whose top face is the taxel layer ``z = 4 mm``,
  covering the taxel grid plus half a pitch (18.67 mm square centred at (12.37, 11.82) mm),
  down to ``z = −1 mm`` (the link surface);
* ``palm4x6`` (24 taxels): one box, top face ``z = 5 mm``, the grid plus 0.36 pitch, down to
  ``z = −3 mm`` (the palm surface);
* ``tip`` (curved, 30 taxels): the tactile core's surface fit ``Q(p) = (x/a)² + ((z−z0)/c)²
  + (max(y−y0, 0)/b)² = 1`` (a = 14.379, b = 24.555, c = 16.384, z0 = 10.002, y0 = 13.065 mm):
  an ellipsoid ``E1`` centred at ``(0, y0, z0)`` with semi-axes ``(a, b, c)`` is exact for
  ``y ≥ y0``; a second ellipsoid ``E2`` centred at ``(0, 3.8, z0)`` with semi-axes
  ``(a, 12, c)`` fills the cylindrical part (exact at the lowest taxel row y = 3.8 mm, at
  most ≈0.5 mm inside the fit between rows). The back of the tip (``z < 8 mm``, no taxels)
  is covered by a non-sensing ``shield`` box on the link, so touches there are not reported.

Normals are inward (into the link), as everywhere in copskin.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["PadGeom", "PAD_GEOMS", "TIP_SHIELD", "TIP_FIT", "pad_normals", "pad_distance", "surface_normal_force"]

_MM = 1e-3
#: the tactile core's curved-tip surface fit (m): a, b, c, z0, y0
TIP_FIT = dict(a=14.379 * _MM, b=24.555 * _MM, c=16.384 * _MM, z0=10.002 * _MM, y0=13.065 * _MM)


@dataclass(frozen=True)
class PadGeom:
    """One primitive of a pad: ``kind`` ``"box"`` (``size`` = half sizes) or ``"ellipsoid"``
    (``size`` = semi-axes), centred at ``pos`` in the module frame, axes along the module's."""

    kind: str
    pos: np.ndarray
    size: np.ndarray


def _box(lo, hi) -> PadGeom:
    lo, hi = np.asarray(lo, float) * _MM, np.asarray(hi, float) * _MM
    return PadGeom("box", 0.5 * (lo + hi), 0.5 * (hi - lo))


_P = 4.6667  # mm
_PX, _PY = 7.24, 7.17
_f = TIP_FIT
PAD_GEOMS: dict[str, tuple[PadGeom, ...]] = {
    "patch4x4": (_box((0.7 + 0.5 * _P, 0.15 + 0.5 * _P, -1.0), (0.7 + 4.5 * _P, 0.15 + 4.5 * _P, 4.0)),),
    "palm4x6": (_box((_PX - 23.7 - 0.36 * _PX, _PY - 17.8 - 0.36 * _PY, -3.0),
                     (6 * _PX - 23.7 + 0.36 * _PX, 4 * _PY - 17.8 + 0.36 * _PY, 5.0)),),
    "tip": (PadGeom("ellipsoid", np.array([0.0, _f["y0"], _f["z0"]]), np.array([_f["a"], _f["b"], _f["c"]])),
            PadGeom("ellipsoid", np.array([0.0, 3.8 * _MM, _f["z0"]]), np.array([_f["a"], 12.0 * _MM, _f["c"]]))),
}
#: non-sensing box on the back of the curved tip (module frame), enclosing the pads' back
TIP_SHIELD = _box((-14.5, -11.6, -6.5), (14.5, 37.7, 8.0))


def _ellipsoid_q(g: PadGeom, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    u = (p - g.pos) / g.size
    q = np.sqrt(np.maximum(np.einsum("...i,...i->...", u, u), 1e-300))
    grad = u / g.size  # ∝ ∇Q (outward)
    return q, grad


def pad_distance(kind: str, points) -> np.ndarray:
    """Approximate distance (m) from points ``(..., 3)`` in ``S`` to the pad's sensing surface:
    the top face for boxes (``|z − z_top|``); for the tip the first-order distance
    ``|√Q − 1| / ‖∇√Q‖`` to the nearer ellipsoid's surface (exact to second order)."""
    p = np.asarray(points, dtype=np.float64)
    geoms = PAD_GEOMS[kind]
    if kind != "tip":
        g = geoms[0]
        return np.abs(p[..., 2] - (g.pos[2] + g.size[2]))
    # the union's surface: outside both, distance to the nearer; use the larger of (1 − √Q)
    best = None
    for g in geoms:
        q, grad = _ellipsoid_q(g, p)
        gn = np.linalg.norm(grad, axis=-1) / q  # ‖∇√Q‖ = ‖∇Q‖ / (2√Q), ∇Q = 2 grad
        d = (q - 1.0) / np.maximum(gn, 1e-12)  # signed, > 0 outside
        best = d if best is None else np.minimum(best, d)
    return np.abs(best)


def pad_normals(kind: str, points) -> np.ndarray:
    """Inward unit surface normals ``(..., 3)`` of the module's sensing surface at points
    ``(..., 3)`` in ``S``.

    Boxes: ``(0, 0, −1)`` (the sensing face). Tip: ``−∇Q/‖∇Q‖`` of the tactile core's surface
    fit, ``∇Q ∝ (x/a², max(y − y0, 0)/b², (z − z0)/c²)`` (the pads approximate that surface)."""
    p = np.asarray(points, dtype=np.float64)
    if kind != "tip":
        out = np.zeros(p.shape)
        out[..., 2] = -1.0
        return out
    f = TIP_FIT
    g = np.stack([p[..., 0] / f["a"] ** 2, np.maximum(p[..., 1] - f["y0"], 0.0) / f["b"] ** 2,
                  (p[..., 2] - f["z0"]) / f["c"] ** 2], axis=-1)
    norm = np.linalg.norm(g, axis=-1, keepdims=True)
    return -g / np.maximum(norm, 1e-300)


def surface_normal_force(force, point, kinds):
    """``(f·n) n`` per module with ``n`` the module's inward sensing-surface normal at ``point``
    (:func:`pad_normals`, what the simulator projects its contact force on): ``force``, ``point``
    torch tensors ``(..., M, 3)`` in each module's frame, ``kinds`` the ``M`` module kinds."""
    import torch

    pts = point.detach().cpu().numpy()
    n = torch.from_numpy(np.stack([pad_normals(k, pts[..., i, :]) for i, k in enumerate(kinds)], axis=-2))
    n = n.to(force)
    return (force * n).sum(-1, keepdim=True) * n
