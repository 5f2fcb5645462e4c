"""What the viewer draws for one frame of touch: taxel dots and arrows, and CoP arrows, in W.

Pure numpy (no viser, no MuJoCo), so every number the page shows is testable here.

Inputs per frame: the module frames in the world, ``R_WS (M, 3, 3)`` (columns: the sensor axes
in W) and ``p_WS (M, 3)`` m (from the hand's kinematics at the current joint angles,
:mod:`.kinematics`), the taxel positions ``x_S (T, 3)`` m in their module's sensor frame with
``module_of (T,)`` the module row of each taxel (module order), and the sensor-frame taxel
forces ``f_S (T, 3)`` N (forces acting on the robot, so a press points *into* the skin).

Per taxel ``i`` of module ``m``:

* position ``p_i = p_WS[m] + R_WS[m] x_S,i`` and force ``f_W,i = R_WS[m] f_S,i``;
* level ``s_i = clip(|f_S,i| / force_max, 0, 1)`` (the norm is frame-independent);
* colour ``c(s_i)``: piecewise-linear through :data:`COLOR_STOPS` (grey at rest, yellow,
  orange, red at ``force_max``), uint8 RGB;
* dot radius ``r_i = dot_min + (dot_max − dot_min) s_i`` m;
* arrow (segment) from ``p_i − k_taxel f_W,i`` to ``p_i``: it ends on the skin and points
  along the force on the link, ``k_taxel`` m per N.

Per module ``m`` with CoP ``(F_S, P_S, active)`` (:func:`copskin.tactile.cop.taxels_to_cop`,
sensor frame): point ``P_W = p_WS[m] + R_WS[m] P_S``, force ``F_W = R_WS[m] F_S``, arrow from
``P_W − k_cop F_W`` to ``P_W`` for active modules only (``k_cop`` 2 cm per N by default).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["MarkerStyle", "TaxelMarkers", "CoPMarkers", "COLOR_STOPS", "force_colors", "taxel_markers",
           "cop_markers", "to_world"]

#: (level s, RGB) stops of the taxel colour ramp
COLOR_STOPS = ((0.0, (150, 150, 155)), (0.25, (255, 225, 60)), (0.6, (255, 140, 20)), (1.0, (220, 20, 20)))


@dataclass(frozen=True)
class MarkerStyle:
    """Scales of the markers: ``force_max`` N (full colour and size), ``dot_min``/``dot_max``
    m (radius at 0 N and at ``force_max``), ``taxel_arrow`` and ``cop_arrow`` m per N."""

    force_max: float = 0.5
    dot_min: float = 0.0007
    dot_max: float = 0.0022
    taxel_arrow: float = 0.02
    cop_arrow: float = 0.02

    def __post_init__(self):
        for name in ("force_max", "dot_min", "dot_max", "taxel_arrow", "cop_arrow"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
                raise ValueError(f"{name}: expected a finite number > 0, got {v!r}")
        if self.dot_max < self.dot_min:
            raise ValueError(f"dot_max: expected >= dot_min {self.dot_min}, got {self.dot_max}")


@dataclass(frozen=True)
class TaxelMarkers:
    """Per taxel, world frame: ``positions (T, 3)`` m, ``forces (T, 3)`` N, ``levels (T,)`` in
    [0, 1], ``colors (T, 3)`` uint8, ``radii (T,)`` m, ``segments (T, 2, 3)`` m (tail, head)."""

    positions: np.ndarray
    forces: np.ndarray
    levels: np.ndarray
    colors: np.ndarray
    radii: np.ndarray
    segments: np.ndarray


@dataclass(frozen=True)
class CoPMarkers:
    """Per module, world frame: ``points (M, 3)`` m, ``forces (M, 3)`` N, ``active (M,)``;
    ``arrows (K, 2, 3)`` m (tail, head) and ``rows (K,)`` the module rows of the K active ones."""

    points: np.ndarray
    forces: np.ndarray
    active: np.ndarray
    arrows: np.ndarray
    rows: np.ndarray


def _frames(R_ws, p_ws) -> tuple[np.ndarray, np.ndarray]:
    R = np.asarray(R_ws, dtype=np.float64)
    p = np.asarray(p_ws, dtype=np.float64)
    if R.ndim != 3 or R.shape[1:] != (3, 3):
        raise ValueError(f"R_ws: expected shape (M, 3, 3), got {R.shape}")
    if p.shape != (len(R), 3):
        raise ValueError(f"p_ws: expected shape ({len(R)}, 3), got {p.shape}")
    if not (np.all(np.isfinite(R)) and np.all(np.isfinite(p))):
        raise ValueError("R_ws, p_ws: contain NaN or Inf")
    return R, p


def to_world(R_ws, p_ws, rows, x_s, vectors=None):
    """``p_WS[rows] + R_WS[rows] x_S`` ``(K, 3)``; with ``vectors (K, 3)`` also ``R_WS[rows] v``."""
    R, p = _frames(R_ws, p_ws)
    rows = np.asarray(rows, dtype=np.int64)
    x = np.asarray(x_s, dtype=np.float64)
    pts = p[rows] + np.einsum("kij,kj->ki", R[rows], x)
    if vectors is None:
        return pts
    return pts, np.einsum("kij,kj->ki", R[rows], np.asarray(vectors, dtype=np.float64))


def force_colors(levels) -> np.ndarray:
    """uint8 RGB ``(..., 3)`` of levels in [0, 1] (clipped) through :data:`COLOR_STOPS`."""
    s = np.clip(np.asarray(levels, dtype=np.float64), 0.0, 1.0)
    xs = np.array([k for k, _ in COLOR_STOPS])
    rgb = np.array([c for _, c in COLOR_STOPS], dtype=np.float64)
    out = np.stack([np.interp(s, xs, rgb[:, a]) for a in range(3)], axis=-1)
    return np.rint(out).astype(np.uint8)


def taxel_markers(R_ws, p_ws, module_of, positions_s, forces_s, style: MarkerStyle = MarkerStyle()) -> TaxelMarkers:
    """The taxel markers of the module docstring (``T`` taxels, ``M`` modules)."""
    R, p = _frames(R_ws, p_ws)
    rows = np.asarray(module_of)
    x = np.asarray(positions_s, dtype=np.float64)
    f = np.asarray(forces_s, dtype=np.float64)
    T = len(x)
    if x.shape != (T, 3):
        raise ValueError(f"positions_s: expected shape (T, 3), got {x.shape}")
    if rows.shape != (T,) or not np.issubdtype(rows.dtype, np.integer) or (T and not (
            0 <= rows.min() and rows.max() < len(R))):
        raise ValueError(f"module_of: expected ({T},) integer module rows in [0, {len(R)}), "
                         f"got {rows.dtype} {rows.shape}")
    if f.shape != (T, 3):
        raise ValueError(f"forces_s: expected shape ({T}, 3) N, got {f.shape}")
    if not np.all(np.isfinite(f)):
        raise ValueError("forces_s: contains NaN or Inf")
    pos, f_w = to_world(R, p, rows, x, f)
    levels = np.clip(np.linalg.norm(f, axis=-1) / style.force_max, 0.0, 1.0)
    radii = style.dot_min + (style.dot_max - style.dot_min) * levels
    segments = np.stack([pos - style.taxel_arrow * f_w, pos], axis=1)
    return TaxelMarkers(pos, f_w, levels, force_colors(levels), radii, segments)


def cop_markers(R_ws, p_ws, force_s, point_s, active, style: MarkerStyle = MarkerStyle()) -> CoPMarkers:
    """The CoP arrows of the module docstring from per-module ``force_s``, ``point_s`` ``(M, 3)``
    (sensor frames) and ``active (M,)``."""
    R, p = _frames(R_ws, p_ws)
    M = len(R)
    F = np.asarray(force_s, dtype=np.float64)
    P = np.asarray(point_s, dtype=np.float64)
    on = np.asarray(active)
    if F.shape != (M, 3) or P.shape != (M, 3):
        raise ValueError(f"force_s, point_s: expected shape ({M}, 3), got {F.shape} and {P.shape}")
    if on.shape != (M,) or on.dtype != bool:
        raise ValueError(f"active: expected a bool array of shape ({M},), got {on.dtype} {on.shape}")
    if not (np.all(np.isfinite(F)) and np.all(np.isfinite(P))):
        raise ValueError("force_s, point_s: contain NaN or Inf")
    pts, f_w = to_world(R, p, np.arange(M), P, F)
    rows = np.nonzero(on)[0]
    arrows = np.stack([pts[rows] - style.cop_arrow * f_w[rows], pts[rows]], axis=1).reshape(len(rows), 2, 3)
    return CoPMarkers(pts, f_w, on.copy(), arrows, rows)
