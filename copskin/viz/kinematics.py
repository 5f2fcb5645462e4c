"""The hand's geometry and pose for the viewer, from the MuJoCo model (no hand-written shapes).

:class:`HandKinematics` holds an ``MjModel`` of the hand (:func:`copskin.robot.allegro.build_model`
by default; any scene built on it, e.g. the emulator's probe scene) and its own ``MjData``.
:meth:`~HandKinematics.pose` sets the 16 joint angles ``q`` (canonical order
``index_0 .. thumb_3``, rad) and runs ``mj_kinematics``; it returns, in the world frame W:

* ``body_pos (B, 3)`` m and ``body_wxyz (B, 4)`` of the bodies that carry drawn geoms
  (MuJoCo's ``xpos``/``xquat``, quaternions w, x, y, z as viser takes them), and the same
  relative to each body's nearest drawn ancestor (:attr:`HandKinematics.parents`, −1: the
  world): ``local_pos = R_aᵀ (p_b − p_a)``, ``local_wxyz = q̄_a ⊗ q_b`` — the page nests the
  bodies as the kinematic tree, so a joint motion changes one local rotation and pads, fixed
  on their links, never move locally;
* ``module_R (M, 3, 3)`` and ``module_p (M, 3)``: the sensor frames ``S`` of the modules
  (sites ``module/<name>``; ``R_WS`` columns are the sensor axes in W), module order.

:attr:`~HandKinematics.geoms` lists each drawn geom once (:class:`GeomShape`: its body row,
type, MuJoCo ``size``, pose in its body frame, RGBA) so the page adds them once and then only
moves the body frames. Only the hand is drawn (the bodies under ``palm``: a scene's probe or
object has joints this pose does not know); geoms in groups ≥ 3 (helpers) and fully transparent
geoms are not drawn.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from copskin.robot.allegro import build_model
from copskin.robot.hand_data import JOINT_NAMES

__all__ = ["GeomShape", "HandPose", "HandKinematics", "geom_mesh", "quat_mul", "camera_facing"]

DRAWN_TYPES = ("plane", "hfield", "sphere", "capsule", "ellipsoid", "cylinder", "box", "mesh")


@dataclass(frozen=True)
class GeomShape:
    """One drawn geom: ``name``, ``body`` (row in :attr:`HandKinematics.bodies`), ``kind``
    (``"box"``, ``"sphere"``, ``"ellipsoid"``, ``"capsule"``, ``"cylinder"``, ``"mesh"``),
    ``size (3,)`` MuJoCo half-sizes / radii (m), ``pos (3,)`` and ``wxyz (4,)`` in the body
    frame, ``rgba (4,)`` in [0, 1]; ``mesh`` ``(vertices (V, 3), faces (F, 3))`` for meshes."""

    name: str
    body: int
    kind: str
    size: np.ndarray
    pos: np.ndarray
    wxyz: np.ndarray
    rgba: np.ndarray
    mesh: tuple | None = None


@dataclass(frozen=True)
class HandPose:
    """The pose of the module docstring at joint angles ``q (16,)``."""

    q: np.ndarray
    body_pos: np.ndarray
    body_wxyz: np.ndarray
    module_R: np.ndarray
    module_p: np.ndarray
    local_pos: np.ndarray | None = None
    local_wxyz: np.ndarray | None = None


def quat_mul(a, b) -> np.ndarray:
    """Hamilton product ``a ⊗ b`` of quaternions ``(..., 4)`` (w, x, y, z)."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    w1, x1, y1, z1 = np.moveaxis(a, -1, 0)
    w2, x2, y2, z2 = np.moveaxis(b, -1, 0)
    return np.stack([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2], axis=-1)


def _icosphere(subdivisions: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """A unit sphere: vertices ``(V, 3)`` and outward-wound faces ``(F, 3)``."""
    t = (1 + 5 ** 0.5) / 2
    v = [(-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0), (0, -1, t), (0, 1, t), (0, -1, -t), (0, 1, -t),
         (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1)]
    f = [(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4), (11, 10, 2),
         (10, 7, 6), (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8), (3, 8, 9), (4, 9, 5), (2, 4, 11),
         (6, 2, 10), (8, 6, 7), (9, 8, 1)]
    verts = [np.array(p, float) / np.linalg.norm(p) for p in v]
    faces = list(f)
    for _ in range(subdivisions):
        cache: dict = {}
        new = []

        def mid(a, b):
            key = (min(a, b), max(a, b))
            if key not in cache:
                m = verts[a] + verts[b]
                verts.append(m / np.linalg.norm(m))
                cache[key] = len(verts) - 1
            return cache[key]

        for a, b, c in faces:
            ab, bc, ca = mid(a, b), mid(b, c), mid(c, a)
            new += [(a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca)]
        faces = new
    return np.array(verts), np.array(faces, dtype=np.uint32)


def _cylinder(n: int = 20) -> tuple[np.ndarray, np.ndarray]:
    """A closed unit cylinder along z, radius 1, z in [−1, 1]."""
    a = 2 * np.pi * np.arange(n) / n
    ring = np.stack([np.cos(a), np.sin(a)], -1)
    verts = np.concatenate([np.c_[ring, -np.ones(n)], np.c_[ring, np.ones(n)], [[0, 0, -1], [0, 0, 1]]])
    faces = []
    for i in range(n):
        j = (i + 1) % n
        faces += [(i, j, n + j), (i, n + j, n + i), (2 * n, j, i), (2 * n + 1, n + i, n + j)]
    return verts, np.array(faces, dtype=np.uint32)


def geom_mesh(shape: GeomShape) -> tuple[np.ndarray, np.ndarray]:
    """Triangle mesh ``(vertices (V, 3) m, faces (F, 3))`` of a geom in its own frame (boxes
    excepted: the page draws those as boxes of size ``2 · size``)."""
    s = np.asarray(shape.size, dtype=np.float64)
    if shape.kind == "mesh":
        return shape.mesh
    if shape.kind == "sphere":
        v, f = _icosphere()
        return v * s[0], f
    if shape.kind == "ellipsoid":
        v, f = _icosphere()
        return v * s, f
    if shape.kind == "cylinder":
        v, f = _cylinder()
        return v * np.array([s[0], s[0], s[1]]), f
    if shape.kind == "capsule":
        v, f = _icosphere()
        v = v * s[0]
        v[:, 2] += np.sign(v[:, 2]) * s[1]
        return v, f
    if shape.kind == "box":
        h = s
        corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float) * h
        faces = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1], [2, 3, 7], [2, 7, 6],
                          [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]], dtype=np.uint32)
        return corners, faces
    raise ValueError(f"shape.kind: no mesh for {shape.kind!r}")


class HandKinematics:
    """Geometry and forward kinematics of the hand (see the module docstring).

    Args:
        model: an ``MjModel`` with the hand's 16 joints and ``module/<name>`` sites (default
            :func:`copskin.robot.allegro.build_model`).
        modules: module names, in the order of the rows of ``module_R``/``module_p``
            (default the 18 of :func:`copskin.tactile.xela.module_names`).
    """

    def __init__(self, model=None, modules=None):
        import mujoco

        from copskin.tactile.xela import module_names

        if model is None:
            model = build_model()
        self.mujoco, self.model = mujoco, model
        self.data = mujoco.MjData(model)
        self.modules = tuple(module_names() if modules is None else modules)
        try:
            self._qadr = np.array([model.jnt_qposadr[model.joint(j).id] for j in JOINT_NAMES])
            self._sites = np.array([model.site(f"module/{m}").id for m in self.modules])
        except KeyError as e:
            raise ValueError(f"model: expected the hand's joints and module/<name> sites ({e})") from None
        self.q0 = self.data.qpos[self._qadr].copy()
        names = {int(mujoco.mjtGeom.__members__[f"mjGEOM_{k.upper()}"]): k for k in DRAWN_TYPES}
        palm = model.body("palm").id if "palm" in [model.body(i).name for i in range(model.nbody)] else 0
        hand = {b for b in range(1, model.nbody) if self._descends(model, b, palm)}
        geoms, bodies, order = [], [], []
        for g in range(model.ngeom):
            kind = names.get(int(model.geom_type[g]))
            if kind in (None, "plane", "hfield") or model.geom_group[g] >= 3 or model.geom_rgba[g, 3] <= 0:
                continue
            b = int(model.geom_bodyid[g])
            if b not in hand:  # world geoms, probes, objects: not the hand
                continue
            if b not in bodies:
                bodies.append(b)
                order.append(b)
            mesh = None
            if kind == "mesh":
                mid = int(model.geom_dataid[g])
                va, vn = model.mesh_vertadr[mid], model.mesh_vertnum[mid]
                fa, fn = model.mesh_faceadr[mid], model.mesh_facenum[mid]
                mesh = (model.mesh_vert[va:va + vn].copy(), model.mesh_face[fa:fa + fn].astype(np.uint32))
            geoms.append(GeomShape(model.geom(g).name or f"geom{g}", bodies.index(b), kind,
                                   model.geom_size[g].copy(), model.geom_pos[g].copy(), model.geom_quat[g].copy(),
                                   model.geom_rgba[g].copy(), mesh))
        # keep the tree order (a parent before its children) and find each body's drawn ancestor
        bodies.sort()
        geoms = [GeomShape(g.name, bodies.index(order[g.body]), g.kind, g.size, g.pos, g.wxyz, g.rgba, g.mesh)
                 for g in geoms]
        self.bodies = np.array(bodies, dtype=np.int64)
        parents = []
        for b in bodies:
            a = int(model.body_parentid[b])
            while a > 0 and a not in bodies:
                a = int(model.body_parentid[a])
            parents.append(bodies.index(a) if a in bodies else -1)
        self.parents = np.array(parents, dtype=np.int64)
        self.body_names = tuple(model.body(b).name or f"body{b}" for b in bodies)
        self.geoms = tuple(geoms)

    @staticmethod
    def _descends(model, body: int, root: int) -> bool:
        while body > 0:
            if body == root:
                return True
            body = int(model.body_parentid[body])
        return root == 0

    def pose(self, q=None) -> HandPose:
        """Forward kinematics at joint angles ``q (16,)`` rad (``None``: the model's ``qpos0``)."""
        qv = self.q0 if q is None else np.asarray(q, dtype=np.float64)
        if qv.shape != (16,) or not np.all(np.isfinite(qv)):
            raise ValueError(f"q: expected 16 finite joint angles (rad), got shape {np.shape(q)}")
        d = self.data
        d.qpos[self._qadr] = qv
        self.mujoco.mj_kinematics(self.model, d)
        R = d.site_xmat[self._sites].reshape(-1, 3, 3).copy()
        pos, wxyz = d.xpos[self.bodies].copy(), d.xquat[self.bodies].copy()
        has = self.parents >= 0
        a = np.where(has, self.parents, 0)
        Ra = d.xmat[self.bodies[a]].reshape(-1, 3, 3)
        local_pos = np.where(has[:, None], np.einsum("kji,kj->ki", Ra, pos - pos[a]), pos)
        conj = wxyz[a] * np.array([1.0, -1.0, -1.0, -1.0])
        local_wxyz = np.where(has[:, None], quat_mul(conj, wxyz), wxyz)
        return HandPose(qv.copy(), pos, wxyz, R, d.site_xpos[self._sites].copy(), local_pos, local_wxyz)


def camera_facing(pose: HandPose, modules, module: str, distance: float = 0.1,
                  lift: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """A camera ``(position, look_at)`` in W looking at ``module``'s pad from ``distance`` m
    outside it: ``look_at = c_W`` the taxel centroid, ``position = c_W − distance · d`` with
    ``d = normalize(n̄_W − lift · z_W)``, ``n̄_W`` the mean inward normal (the camera sits on the
    outer side) tilted ``lift`` toward the hand's up axis ``z``; ``modules`` names the rows of
    ``pose.module_R``."""
    from copskin.tactile.xela import allegro_right

    names = list(modules)
    if module not in names:
        raise ValueError(f"module: expected one of {names}, got {module!r}")
    if not (np.isfinite(distance) and distance > 0):
        raise ValueError(f"distance: expected a finite number of metres > 0, got {distance!r}")
    arr = allegro_right()[module]
    row = names.index(module)
    R, p = pose.module_R[row], pose.module_p[row]
    centre = p + R @ arr.positions.numpy().mean(0)
    d = R @ arr.normals.numpy().mean(0)
    d = d / np.linalg.norm(d) - lift * np.array([0.0, 0.0, 1.0])
    d /= np.linalg.norm(d)
    return centre - distance * d, centre
