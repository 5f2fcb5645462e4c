"""The XELA uSkin curved fingertip (model ``uSCuAH``, 30 taxels): table, surface fit, normals.

Module frame ``S`` (hardware.md §2): ``y`` along the finger toward the tip, ``x`` across the
pad, ``z`` out of the pad; metres. The vendor table gives each taxel's position and its frame
orientation as a pair of rotation angles whose composition order is undocumented, so the
normals here come from the *surface geometry*, and the angles only serve as a check and to
fix the in-plane (``x``) axis of each taxel frame.

Surface model (5 parameters, symmetric in ``x``): an elliptic cylinder along ``y`` closed by
an ellipsoidal cap toward the tip,

    Q(p) = (x/a)² + ((z − z0)/c)² + (max(y − y0, 0)/b)²,      surface: Q(p) = 1.

``Q`` is C¹ across ``y = y0``, so normals are continuous. The outward normal is
``∇Q/‖∇Q‖`` with ``∇Q ∝ (x/a², max(y − y0, 0)/b², (z − z0)/c²)``; the inward normal
(project convention, ``f · n > 0`` for a press) is its negative. The fit minimises the
first-order geometric distance ``(√Q − 1)/‖∇√Q‖`` over the 30 taxel positions by
Levenberg–Marquardt (numpy, central differences, fixed start: deterministic).
Result (:data:`TIP_SURFACE`): a = 14.379 mm, c = 16.384 mm, z0 = 10.002 mm,
y0 = 13.065 mm, b = 24.555 mm; residual RMS 0.145 mm, max 0.238 mm.

Angle convention (measured by :func:`angle_agreement`, angles between the surface normal and
the angle-derived taxel ``z`` axis over the 30 taxels):

=========  ============================================  ========  =======
order      meaning                                       median    max
=========  ============================================  ========  =======
``xyz``    fixed axes x, then y, then z: R = Rz·Ry·Rx     6.2°      10.4°
           (the URDF ``rpy`` convention) — **chosen**
``listed`` fixed axes in the table's order (ry then rz:   7.4°      10.4°
           R = Rz·Ry; ry then rx: R = Rx·Ry)
``zyx``    fixed axes z, then y, then x: R = Rx·Ry·Rz     7.4°      32.0°
``intrinsic`` moving axes in the table's order            6.7°      32.0°
=========  ============================================  ========  =======

``xyz`` is the best on both measures (it equals ``listed`` on the ``rz`` taxels and
``intrinsic`` on the ``rx`` ones). The remaining ≈8–10° on the side rows is in the data: the
table says ``ry 90`` (horizontal normal) at z = 12.54 mm, but the three cross-section levels
(14.3, 12.54), (11.5, 20.0), (3.9, 25.74) mm fix a conic whose normal there tilts ≈8° up.
Angles are whole degrees, positions 0.1 mm: a few degrees of disagreement are expected.
"""

from __future__ import annotations

import numpy as np

__all__ = ["TIP_TABLE", "TIP_GRID", "TIP_SURFACE", "ANGLE_ORDERS", "CHOSEN_ORDER",
           "tip_positions", "fit_tip_surface", "surface_residuals", "surface_normals",
           "angle_rotations", "angle_agreement", "tip_rotations"]

# vendor taxel number: (x, y, z) mm, rotation as listed (axis, degrees) in table order
TIP_TABLE: tuple[tuple[int, tuple[float, float, float], tuple[tuple[str, float], ...]], ...] = (
    (1, (10.1, 30.6, 12.54), (("y", 90), ("z", 30))),
    (2, (12.6, 23.6, 12.54), (("y", 90), ("z", 10))),
    (3, (13.8, 17.3, 12.54), (("y", 90), ("z", 10))),
    (4, (14.3, 10.3, 12.54), (("y", 90),)),
    (5, (14.3, 3.8, 12.54), (("y", 90),)),
    (6, (9.8, 23.0, 20.00), (("y", 50), ("z", 10))),
    (7, (11.0, 16.7, 20.00), (("y", 50), ("z", 10))),
    (8, (11.5, 10.3, 20.00), (("y", 50),)),
    (9, (11.5, 3.8, 20.00), (("y", 50),)),
    (10, (3.7, 33.8, 17.30), (("y", 29), ("x", -48))),
    (11, (3.9, 29.6, 21.55), (("y", 26), ("x", -31))),
    (12, (3.9, 23.0, 24.44), (("y", 22), ("x", -10))),
    (13, (3.9, 16.9, 25.44), (("y", 21), ("x", -10))),
    (14, (3.9, 10.3, 25.74), (("y", 18),)),
    (15, (3.9, 3.8, 25.74), (("y", 18),)),
    (16, (-3.7, 33.8, 17.30), (("y", -29), ("x", -48))),
    (17, (-3.9, 29.6, 21.55), (("y", -26), ("x", -31))),
    (18, (-3.9, 23.0, 24.44), (("y", -22), ("x", -10))),
    (19, (-3.9, 16.9, 25.44), (("y", -21), ("x", -10))),
    (20, (-3.9, 10.3, 25.74), (("y", -18),)),
    (21, (-3.9, 3.8, 25.74), (("y", -18),)),
    (22, (-9.8, 23.0, 20.00), (("y", -50), ("z", -10))),
    (23, (-11.0, 16.7, 20.00), (("y", -50), ("z", -10))),
    (24, (-11.5, 10.3, 20.00), (("y", -50),)),
    (25, (-11.5, 3.8, 20.00), (("y", -50),)),
    (26, (-10.1, 30.6, 12.54), (("y", -90), ("z", -30))),
    (27, (-12.6, 23.6, 12.54), (("y", -90), ("z", -10))),
    (28, (-13.8, 17.3, 12.54), (("y", -90), ("z", -10))),
    (29, (-14.3, 10.3, 12.54), (("y", -90),)),
    (30, (-14.3, 3.8, 12.54), (("y", -90),)),
)

# display layout, vendor numbers: rows tip→base, columns left→right (increasing x), 0 = empty
TIP_GRID_VENDOR = (
    (0, 0, 16, 10, 0, 0),
    (0, 26, 17, 11, 1, 0),
    (27, 22, 18, 12, 6, 2),
    (28, 23, 19, 13, 7, 3),
    (29, 24, 20, 14, 8, 4),
    (30, 25, 21, 15, 9, 5),
)
#: the same layout as taxel indices k = number − 1, −1 for empty cells
TIP_GRID = tuple(tuple(v - 1 for v in row) for row in TIP_GRID_VENDOR)

#: fitted surface parameters (a, c, z0, y0, b) in metres, see the module docstring;
#: ``tests/tactile/test_xela.py`` re-fits them from :data:`TIP_TABLE`.
TIP_SURFACE = (14.37909164e-3, 16.38417242e-3, 10.00199120e-3, 13.06544572e-3, 24.55537072e-3)

ANGLE_ORDERS = ("xyz", "zyx", "listed", "intrinsic")
CHOSEN_ORDER = "xyz"


def tip_positions() -> np.ndarray:
    """``(30, 3)`` taxel positions in metres, row k = vendor taxel k + 1."""
    return np.array([p for _, p, _ in TIP_TABLE], dtype=np.float64) * 1e-3


def _grad_terms(params, points):
    a, c, z0, y0, b = params
    x, y, z = points[:, 0], points[:, 1], points[:, 2]
    u = np.maximum(y - y0, 0.0)
    q = (x / a) ** 2 + ((z - z0) / c) ** 2 + (u / b) ** 2
    g = np.stack([x / a**2, u / b**2, (z - z0) / c**2], axis=1)  # ∇Q / 2
    return q, g


def surface_residuals(params, points) -> np.ndarray:
    """First-order signed distance ``(√Q − 1)/‖∇√Q‖`` of ``points (M, 3)`` (m) → ``(M,)``.

    Positive outside the surface."""
    q, g = _grad_terms(params, np.asarray(points, dtype=np.float64))
    s = np.sqrt(q)
    return (s - 1.0) * s / np.linalg.norm(g, axis=1)


def surface_normals(params, points) -> np.ndarray:
    """Outward unit normals ``∇Q/‖∇Q‖`` at ``points (M, 3)`` → ``(M, 3)``."""
    _, g = _grad_terms(params, np.asarray(points, dtype=np.float64))
    return g / np.linalg.norm(g, axis=1, keepdims=True)


def fit_tip_surface(points=None, iterations: int = 200) -> tuple[np.ndarray, np.ndarray]:
    """Levenberg–Marquardt fit of ``(a, c, z0, y0, b)`` (m) to ``points (M, 3)`` (m).

    Default points: the 30 taxels of :data:`TIP_TABLE`. Works in millimetres internally for
    conditioning; deterministic (fixed start, central differences). Returns
    ``(params (5,), residuals (M,))`` in metres.
    """
    pts = (tip_positions() if points is None else np.asarray(points, dtype=np.float64)) * 1e3
    if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) < 5:
        raise ValueError(f"fit_tip_surface points: expected (M>=5, 3), got {pts.shape}")
    th = np.array([np.abs(pts[:, 0]).max(), np.ptp(pts[:, 2]) + 2.0, pts[:, 2].min() - 2.0,
                   np.median(pts[:, 1]), np.ptp(pts[:, 1])], dtype=np.float64)
    lam = 1e-3

    def cost(t):
        return float((surface_residuals(t, pts) ** 2).sum())

    for _ in range(iterations):
        r = surface_residuals(th, pts)
        jac = np.empty((len(pts), 5))
        for j in range(5):
            h = 1e-6 * max(1.0, abs(th[j]))
            d = np.zeros(5)
            d[j] = h
            jac[:, j] = (surface_residuals(th + d, pts) - surface_residuals(th - d, pts)) / (2 * h)
        hess = jac.T @ jac
        step = np.linalg.solve(hess + lam * np.diag(np.diag(hess)), -jac.T @ r)
        if cost(th + step) < cost(th):
            th, lam = th + step, lam * 0.3
        else:
            lam *= 10.0
        if np.abs(step).max() < 1e-11:
            break
    return th * 1e-3, surface_residuals(th, pts) * 1e-3


def _axis_rotation(axis: str, degrees: float) -> np.ndarray:
    t = np.radians(degrees)
    c, s = np.cos(t), np.sin(t)
    if axis == "x":
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    if axis == "y":
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def angle_rotations(order: str = CHOSEN_ORDER) -> np.ndarray:
    """``(30, 3, 3)`` taxel frames from the table's angles under a composition ``order``.

    ``"xyz"``: fixed axes x, y, z in turn, ``R = Rz·Ry·Rx`` (URDF rpy); ``"zyx"``:
    ``R = Rx·Ry·Rz``; ``"listed"``: fixed axes in the table's order (each later rotation
    multiplies on the left); ``"intrinsic"``: moving axes in the table's order (on the right).
    """
    if order not in ANGLE_ORDERS:
        raise ValueError(f"angle_rotations order: expected one of {ANGLE_ORDERS}, got {order!r}")
    out = np.empty((len(TIP_TABLE), 3, 3))
    for i, (_, _, angles) in enumerate(TIP_TABLE):
        if order in ("xyz", "zyx"):
            d = dict(angles)
            seq = [(ax, d.get(ax, 0.0)) for ax in order]
        else:
            seq = list(angles)
        m = np.eye(3)
        for ax, deg in seq:
            r = _axis_rotation(ax, deg)
            m = m @ r if order == "intrinsic" else r @ m
        out[i] = m
    return out


def angle_agreement(order: str = CHOSEN_ORDER, params=TIP_SURFACE) -> np.ndarray:
    """``(30,)`` angles (degrees) between the surface's outward normal and the angle-derived
    taxel ``z`` axis under ``order``."""
    z = angle_rotations(order)[:, :, 2]
    n = surface_normals(params, tip_positions())
    return np.degrees(np.arccos(np.clip((z * n).sum(1), -1.0, 1.0)))


def tip_rotations(params=TIP_SURFACE, order: str = CHOSEN_ORDER) -> np.ndarray:
    """``(30, 3, 3)`` proper rotations taxel → ``S``: column z = outward surface normal,
    column x = the angle-derived x axis made orthogonal to z (Gram–Schmidt), y = z × x."""
    z = surface_normals(params, tip_positions())
    xa = angle_rotations(order)[:, :, 0]
    x = xa - z * (xa * z).sum(1, keepdims=True)
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=2)
