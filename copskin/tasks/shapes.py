"""Insertion pegs and holes: six heads on one cylindrical handle, holes 10 % larger, as MjSpec builders.

The paper's asset figure is missing, so the dimensions are this project's choice, sized for an
Allegro pinch (fingertip pads ≈ 29 mm wide, 16 mm deep; a 20 mm handle sits between the thumb
and the index/middle tips). All lengths in metres; the numbers below in millimetres.

Peg frame ``P`` (the peg body's frame): origin at the centre of the head's bottom face, ``z``
up the peg's axis. Head: a prism of height ``HEAD_HEIGHT`` = 20 mm over a convex profile in the
``xy`` plane, ``z ∈ [0, 20]``; handle: a cylinder of radius ``HANDLE_RADIUS`` = 10 mm on top,
``z ∈ [20, 80]``. Profiles (each centred on the axis, symmetric about ``x`` and ``y`` or
3-fold, so the principal axes of inertia are the frame's axes):

========  ===================================  ===========  ==================
shape     profile                              inradius     rotational symmetry
========  ===================================  ===========  ==================
circle    radius 15                            15           any
diamond   rhombus, diagonals 40 (x) × 28 (y)   11.47        180°
ellipse   semi-axes 18 (x) × 12 (y)            12           180°
hexagon   regular, circumradius 15 (vertex +x) 12.99        60°
square    side 26                              13           90°
triangle  equilateral, circumradius 22 (+x)    11           120°
========  ===================================  ===========  ==================

Every inradius exceeds the handle's radius, so the handle never overhangs the head.

Chamfered tip (``CHAMFER_HEIGHT`` = 8 mm, ``add_peg(chamfer=0)`` for the straight prism): the
head is the convex hull of its profile scaled by ``k`` at ``z = 0``, the full profile at
``z = 8`` mm and at the top; ``k = 0.9 · 1.1 · r_in / r_out`` (:func:`tip_scale`: circle 0.99,
diamond 0.57, ellipse 0.66, hexagon 0.86, square 0.70, triangle 0.50), so the tip's
circumradius is 90 % of the hole's inradius and the tip enters the hole at any yaw. The
paper's reset turns the peg U(0, 2π) about its axis and the blind policy cannot see the yaw;
with straight prisms a misaligned head lands on the rim. Measured (scripted firm-grasp
descent at 1 cm/s, ``insertion_script``): straight heads go in up to 0.1–0.35 rad off;
chamfered heads are turned into the hole by the rim from 30 % of their symmetry period off
(all six) and from 45 % (square, hexagon); the hexagon, whose head overlaps the hole by at most
0.71 mm (at 30°), is squeezed in at any yaw (docs/insertion.md, the scripted check). Peg dimensions are open in the paper (its figure
is missing); chamfered pegs are the usual industrial design.
Curved profiles (circle, ellipse) are polygons of ``CURVE_SEGMENTS`` = 32 vertices *on* the
curve (the head is at most ``1 − cos(π/32)`` = 0.5 % smaller than the true curve).

Hole (body ``hole``, fixed to the world, frame ``H``: origin at the centre of the hole's floor,
``z`` up): the head's true profile scaled by ``CLEARANCE`` = 1.1 in ``x`` and ``y`` (10 %
tolerance, as in the paper). The free region is a convex polygon ``Q``; for polygon heads ``Q``
is exactly the 1.1-scaled head polygon; for curves ``Q`` circumscribes the 1.1-scaled curve
(the affine image of a regular 32-gon circumscribing the unit circle, so every edge is tangent).
The walls are convex pieces: one box per edge of ``Q``, its inner face on the edge's line, thick
``WALL`` = 15 mm outward, ``HOLE_DEPTH`` = 15 mm high, long enough past the edge's ends to close
the corner (``T·tan(θ/2)``, ``θ`` the exterior angle). Each box lies in the outer half-plane of
its edge and ``Q`` in the inner half-plane of every edge (convexity), so no wall enters the hole.
Under the walls a floor plate (80 × 80 × 4 mm, top face at ``z = 0``) closes the hole.

Lead-in (``add_hole(lead_in=w)``, ``w > 0``; 0 is the plain hole above, bit for bit): the top
``LEAD_IN_DEPTH`` = 6 mm of the walls is a funnel that widens the mouth by ``w`` on every side
(the inner face slopes from ``Q`` at ``z = HOLE_DEPTH − LEAD_IN_DEPTH`` to ``Q`` offset outward by
``w`` at the rim), one convex piece per edge (:func:`lead_in_pieces`) between the two
corners' miter planes, so the pieces close the funnel without entering it; the boxes below are
``HOLE_DEPTH − LEAD_IN_DEPTH`` high. Why: the hand's position noise and the peg's tilt put the
head 4–10 mm off the hole's axis at the reset, where the chamfered tip enters only within
~1.5 mm; a countersunk mouth, the usual design of an assembly hole, guides it in.

A peg is *inserted* when its frame origin is at the hole frame origin: head bottom on the floor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from copskin.robot.spatial import quat_from_matrix, rot_z

__all__ = ["CHAMFER_HEIGHT", "CHAMFER_FIT", "tip_scale", "inradius", "SHAPES", "SYMMETRY", "HEAD_HEIGHT", "HANDLE_RADIUS", "HANDLE_LENGTH", "PEG_LENGTH", "HOLE_DEPTH",
           "WALL", "LEAD_IN_DEPTH", "lead_in_pieces", "FLOOR_HALF", "FLOOR_THICKNESS", "CLEARANCE", "CURVE_SEGMENTS", "head_profile",
           "hole_profile", "wall_boxes", "WallBox", "add_peg", "add_hole", "peg_geom_names",
           "hole_geom_names", "lead_in_geom_names", "check_shape"]

_MM = 1e-3
SHAPES: tuple[str, ...] = ("circle", "diamond", "ellipse", "hexagon", "square", "triangle")
#: smallest rotation (rad) about the axis that maps each head onto itself (0: any)
SYMMETRY: dict[str, float] = {"circle": 0.0, "diamond": math.pi, "ellipse": math.pi, "hexagon": math.pi / 3,
                              "square": math.pi / 2, "triangle": 2 * math.pi / 3}
HEAD_HEIGHT = 20 * _MM
HANDLE_RADIUS = 10 * _MM
HANDLE_LENGTH = 60 * _MM
PEG_LENGTH = HEAD_HEIGHT + HANDLE_LENGTH
HOLE_DEPTH = 15 * _MM
WALL = 15 * _MM
FLOOR_HALF = 40 * _MM
FLOOR_THICKNESS = 4 * _MM
CLEARANCE = 1.1
LEAD_IN_DEPTH = 6 * _MM
CURVE_SEGMENTS = 32
CHAMFER_HEIGHT = 8 * _MM
CHAMFER_FIT = 0.9

_HEAD_RGBA = (0.85, 0.3, 0.25, 1.0)
_HANDLE_RGBA = (0.8, 0.75, 0.65, 1.0)
_HOLE_RGBA = (0.35, 0.45, 0.6, 1.0)


def check_shape(shape: str) -> str:
    if shape not in SHAPES:
        raise ValueError(f"shape: expected one of {SHAPES}, got {shape!r}")
    return shape


def _regular(n: int, circumradius: float, phase: float = 0.0) -> np.ndarray:
    t = phase + 2 * math.pi * np.arange(n) / n
    return circumradius * np.stack([np.cos(t), np.sin(t)], axis=-1)


def _semi_axes(shape: str) -> tuple[float, float]:
    return {"circle": (15 * _MM, 15 * _MM), "ellipse": (18 * _MM, 12 * _MM)}[shape]


def head_profile(shape: str) -> np.ndarray:
    """The head's profile: ``(n, 2)`` vertices (m) in the peg frame's ``xy`` plane, counter-clockwise."""
    check_shape(shape)
    if shape in ("circle", "ellipse"):
        a, b = _semi_axes(shape)
        return _regular(CURVE_SEGMENTS, 1.0) * np.array([a, b])
    if shape == "diamond":
        return np.array([[20, 0], [0, 14], [-20, 0], [0, -14]], dtype=float) * _MM
    if shape == "hexagon":
        return _regular(6, 15 * _MM)
    if shape == "square":
        return np.array([[13, -13], [13, 13], [-13, 13], [-13, -13]], dtype=float) * _MM
    return _regular(3, 22 * _MM)  # triangle


def hole_profile(shape: str) -> np.ndarray:
    """The hole's free region ``Q``: ``(n, 2)`` vertices (m) in the hole frame, counter-clockwise.

    Polygon heads: ``CLEARANCE ×`` the head's vertices. Curves: a polygon circumscribing the
    ``CLEARANCE``-scaled curve (vertices at ``1/cos(π/n)`` of it, half a segment out of phase)."""
    check_shape(shape)
    if shape in ("circle", "ellipse"):
        a, b = _semi_axes(shape)
        n = CURVE_SEGMENTS
        return _regular(n, 1.0 / math.cos(math.pi / n), phase=math.pi / n) * (CLEARANCE * np.array([a, b]))
    return CLEARANCE * head_profile(shape)


@dataclass(frozen=True)
class WallBox:
    """One wall piece in the hole frame: centre (m), rotation angle about ``z`` (rad), half sizes (m)."""

    centre: np.ndarray
    angle: float
    half: np.ndarray


def wall_boxes(shape: str, lead_in: float = 0.0) -> list[WallBox]:
    """One box per edge of :func:`hole_profile` (see the module docstring); with a ``lead_in``
    the boxes stop ``LEAD_IN_DEPTH`` below the rim."""
    q = hole_profile(shape)
    n = len(q)
    height = HOLE_DEPTH - (LEAD_IN_DEPTH if _check_lead_in(lead_in) > 0 else 0.0)
    out = []
    for k in range(n):
        a, b = q[k], q[(k + 1) % n]
        e = b - a
        length = float(np.linalg.norm(e))
        t = e / length
        normal = np.array([t[1], -t[0]])  # outward for a counter-clockwise polygon
        # exterior angles at both ends; extend the box by T·tan(θ/2) to close the corner
        ext = []
        for prev, cur, nxt in ((q[k - 1], a, b), (a, b, q[(k + 2) % n])):
            u, v = cur - prev, nxt - cur
            theta = math.atan2(u[0] * v[1] - u[1] * v[0], float(u @ v))
            ext.append(WALL * math.tan(abs(theta) / 2))
        mid = 0.5 * (a + b) + normal * (WALL / 2) + t * (ext[1] - ext[0]) / 2
        half = np.array([length / 2 + (ext[0] + ext[1]) / 2, WALL / 2, height / 2])
        out.append(WallBox(centre=np.array([mid[0], mid[1], height / 2]), angle=math.atan2(t[1], t[0]),
                           half=half))
    return out


def _check_lead_in(lead_in: float) -> float:
    if not 0.0 <= lead_in < WALL:
        raise ValueError(f"lead_in: expected a funnel width 0 <= w < {WALL} m (the wall's thickness), got {lead_in}")
    return float(lead_in)


def _miters(q: np.ndarray) -> np.ndarray:
    """``(n, 2)`` per vertex of the counter-clockwise convex polygon ``q``: the vector ``m`` with
    ``q + d·m`` at distance ``d`` outside both edge lines through the vertex,
    ``m = (n₁ + n₂) / (1 + n₁·n₂)`` (``n₁, n₂`` the edges' outward unit normals)."""
    e = np.roll(q, -1, axis=0) - q
    nrm = np.stack([e[:, 1], -e[:, 0]], -1) / np.linalg.norm(e, axis=1, keepdims=True)
    n_prev = np.roll(nrm, 1, axis=0)
    return (n_prev + nrm) / (1.0 + np.sum(n_prev * nrm, axis=1, keepdims=True))


def lead_in_pieces(shape: str, lead_in: float) -> list[np.ndarray]:
    """The funnel (module docstring): per edge ``(a, b)`` of :func:`hole_profile`, the ``(8, 3)``
    vertices (m, hole frame) of its convex piece: ``a, b`` at ``z₀ = HOLE_DEPTH − LEAD_IN_DEPTH``,
    ``a + w·mₐ, b + w·m_b`` at the rim (the sloped inner face), and ``a + T·mₐ, b + T·m_b`` at
    ``z₀`` and at the rim (the outer face, ``T = WALL``); ``m`` the corners' miter vectors
    (:func:`_miters`), so neighbouring pieces share their end planes. Empty for ``lead_in = 0``."""
    w = _check_lead_in(lead_in)
    if w == 0:
        return []
    q = hole_profile(shape)
    m = _miters(q)
    z0, z1 = HOLE_DEPTH - LEAD_IN_DEPTH, HOLE_DEPTH
    out = []
    for k in range(len(q)):
        j = (k + 1) % len(q)
        pts = [(q[k], z0), (q[j], z0), (q[k] + w * m[k], z1), (q[j] + w * m[j], z1),
               (q[k] + WALL * m[k], z1), (q[j] + WALL * m[j], z1), (q[k] + WALL * m[k], z0),
               (q[j] + WALL * m[j], z0)]
        out.append(np.array([[p[0], p[1], z] for p, z in pts]))
    return out


def peg_geom_names(shape: str) -> tuple[str, str]:
    """``(head, handle)`` geom names of ``shape``'s head and the shared handle."""
    return f"peg/head/{check_shape(shape)}", "peg/handle"


def hole_geom_names(shape: str, lead_in: float = 0.0) -> tuple[str, ...]:
    """Names of the wall geoms of ``shape``'s hole (the floor ``hole/floor`` is shared): the
    boxes, then with a ``lead_in`` the funnel's pieces (:func:`lead_in_geom_names`)."""
    n = len(hole_profile(check_shape(shape)))
    lead = lead_in_geom_names(shape) if _check_lead_in(lead_in) > 0 else ()
    return tuple(f"hole/{shape}/{k}" for k in range(n)) + lead


def lead_in_geom_names(shape: str) -> tuple[str, ...]:
    """Names of the lead-in's pieces of ``shape``'s hole, ``hole/<shape>/lead<k>`` (one per edge)."""
    return tuple(f"hole/{shape}/lead{k}" for k in range(len(hole_profile(check_shape(shape)))))


def inradius(profile: np.ndarray) -> float:
    """Distance (m) from the origin to the nearest edge line of a convex, origin-centred profile."""
    p, q = profile, np.roll(profile, -1, axis=0)
    e = q - p
    return float(np.min(np.abs(e[:, 0] * p[:, 1] - e[:, 1] * p[:, 0]) / np.linalg.norm(e, axis=1)))


def tip_scale(shape: str) -> float:
    """The chamfered tip's profile scale ``k`` (≤ 1): ``CHAMFER_FIT · CLEARANCE · r_in / r_out``
    of the head (``r_in`` inradius, ``r_out`` circumradius), so the tip's circumradius is 90 %
    of the hole's inradius: the tip enters the hole at any yaw."""
    prof = head_profile(shape)
    r_out = float(np.linalg.norm(prof, axis=1).max())
    return min(1.0, CHAMFER_FIT * CLEARANCE * inradius(prof) / r_out)


def _head_vertices(profile: np.ndarray, k: float = 1.0, chamfer: float = 0.0) -> list[float]:
    """The head's convex hull: the profile scaled by ``k`` at ``z = 0`` (the tip), the full
    profile at ``z = chamfer`` and at ``z = HEAD_HEIGHT`` (``chamfer = 0``: a straight prism)."""
    n = len(profile)
    if chamfer <= 0 or k >= 1.0:
        v = np.zeros((2 * n, 3))
        v[:n, :2], v[n:, :2] = profile, profile
        v[n:, 2] = HEAD_HEIGHT
        return v.ravel().tolist()
    v = np.zeros((3 * n, 3))
    v[:n, :2], v[n:2 * n, :2], v[2 * n:, :2] = k * profile, profile, profile
    v[n:2 * n, 2], v[2 * n:, 2] = chamfer, HEAD_HEIGHT
    return v.ravel().tolist()


def add_peg(spec, shapes=SHAPES, name: str = "peg", pos=(0.0, 0.0, 0.0), quat=(1.0, 0.0, 0.0, 0.0),
            density: float = 400.0, friction=(0.15, 0.005, 0.0001), joint: str = "free",
            chamfer: float = CHAMFER_HEIGHT):
    """Add a free body ``name`` with the handle and one head geom per shape in ``shapes``.

    The heads overlap (they share the frame); a scene with several keeps one active per
    simulation by collision bits (see :mod:`copskin.tasks.insertion_scene`). The body's inertia
    is computed by MuJoCo from the geoms at ``density`` (kg/m³), so with several heads set it per
    simulation. Heads are convex meshes ``peg/<shape>`` (``maxhullvert`` unlimited); the handle
    a cylinder. ``joint``: ``"free"`` (a 6-DOF peg) or ``"slide"`` (translation along the
    world ``z`` only, for geometry checks). ``chamfer`` (m): the height of the head's chamfered
    tip (:func:`tip_scale`; 0: a straight prism). Returns the body."""
    import mujoco

    shapes = tuple(check_shape(s) for s in shapes)
    if not shapes:
        raise ValueError("add_peg shapes: expected at least one shape")
    body = spec.worldbody.add_body(name=name, pos=list(map(float, pos)), quat=list(map(float, quat)))
    if joint == "free":
        body.add_freejoint(name=f"{name}/free")
    elif joint == "slide":
        body.add_joint(name=f"{name}/slide", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[0.0, 0.0, 1.0])
    else:
        raise ValueError(f"add_peg joint: expected 'free' or 'slide', got {joint!r}")
    z_handle = HEAD_HEIGHT + HANDLE_LENGTH / 2
    body.add_geom(name=f"{name}/handle", type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                  size=[HANDLE_RADIUS, HANDLE_LENGTH / 2, 0.0], pos=[0.0, 0.0, z_handle], density=density,
                  friction=list(friction), rgba=_HANDLE_RGBA)
    for s in shapes:
        if not 0.0 <= chamfer < HEAD_HEIGHT:
            raise ValueError(f"add_peg chamfer: expected 0 <= chamfer < {HEAD_HEIGHT} m, got {chamfer}")
        mesh = spec.add_mesh(name=f"{name}/{s}", uservert=_head_vertices(head_profile(s), tip_scale(s), chamfer))
        body.add_geom(name=f"{name}/head/{s}", type=mujoco.mjtGeom.mjGEOM_MESH, meshname=mesh.name,
                      density=density, friction=list(friction), rgba=_HEAD_RGBA)
    body.add_site(name=f"{name}/origin", size=[0.002, 0.002, 0.002], group=4, rgba=(0, 1, 0, 1))
    return body


def add_hole(spec, shapes=SHAPES, name: str = "hole", pos=(0.0, 0.0, 0.0), yaw: float = 0.0,
             friction=(0.2, 0.005, 0.0001), shape_bodies: bool = False, lead_in: float = 0.0):
    """Add a static body ``name`` (no joint: fixed to the world / table) at ``pos`` with ``yaw``
    (rad) about ``z``: the floor plate ``<name>/floor`` and the walls of every shape in
    ``shapes`` (geoms ``<name>/<shape>/<k>``, boxes). ``pos`` is the floor's top centre (the
    hole frame origin). ``shape_bodies``: each shape's walls on their own static child body
    ``<name>/<shape>`` (the same frame), so that a scene can switch a wall set off at the body
    level (:func:`copskin.tasks.insertion_scene.select_shapes`). ``lead_in`` (m): the funnel's
    width (module docstring; 0: none), convex meshes ``<name>/<shape>/lead<k>``. Returns the body."""
    import mujoco

    shapes = tuple(check_shape(s) for s in shapes)
    _check_lead_in(lead_in)
    body = spec.worldbody.add_body(name=name, pos=list(map(float, pos)),
                                   quat=quat_from_matrix(rot_z(float(yaw))).tolist())
    body.add_geom(name=f"{name}/floor", type=mujoco.mjtGeom.mjGEOM_BOX,
                  size=[FLOOR_HALF, FLOOR_HALF, FLOOR_THICKNESS / 2], pos=[0.0, 0.0, -FLOOR_THICKNESS / 2],
                  friction=list(friction), rgba=_HOLE_RGBA)
    for s in shapes:
        parent = body.add_body(name=f"{name}/{s}") if shape_bodies else body
        for k, w in enumerate(wall_boxes(s, lead_in)):
            parent.add_geom(name=f"{name}/{s}/{k}", type=mujoco.mjtGeom.mjGEOM_BOX, size=w.half.tolist(),
                            pos=w.centre.tolist(), quat=quat_from_matrix(rot_z(w.angle)).tolist(),
                            friction=list(friction), rgba=_HOLE_RGBA)
        for k, v in enumerate(lead_in_pieces(s, lead_in)):
            mesh = spec.add_mesh(name=f"{name}/{s}/lead{k}", uservert=v.ravel().tolist())
            parent.add_geom(name=f"{name}/{s}/lead{k}", type=mujoco.mjtGeom.mjGEOM_MESH, meshname=mesh.name,
                            friction=list(friction), rgba=_HOLE_RGBA)
    body.add_site(name=f"{name}/origin", size=[0.002, 0.002, 0.002], group=4, rgba=(0, 1, 0, 1))
    return body
