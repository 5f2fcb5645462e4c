"""The peg-in-hole scene: the Allegro hand palm-down above a table, one peg body, one hole body.

World frame ``W``: ``z`` up, the table's top at ``table_top`` (m). The palm frame ``B`` sits at
``palm_pos`` with rotation ``Ry(π/2)``: the palmar side (``+x_B``) faces down (``−z_W``) and the
fingers (``+z_B``) point along ``+x_W``, so flexing the fingers curls them down under the palm
(a top-down grasp). The thumb comes from the wrist side (``−x_W``) below the palm.

One compiled model holds every shape, so that one ``mujoco.batch`` serves ``shape="all"``
(environments cycle through the shapes, one policy for all):

* body ``peg`` (free joint ``peg/free``): the shared handle ``peg/handle`` and one head mesh per
  shape ``peg/head/<shape>``, overlapping in the peg frame;
* body ``hole`` (static, fixed to the world): the floor ``hole/floor`` and the walls of every
  shape ``hole/<shape>/<k>``, all on the same hole frame;
* per simulation, :func:`select_shapes` keeps one head and one wall set collidable (the others
  get ``contype = conaffinity = 0`` and alpha 0) and gives the peg body that shape's mass
  properties (MuJoCo's own, from a one-shape compile at the same density, scaled to the mass).
  On MuJoCo Warp, whose collision bits are one set for all worlds, the others are parked out
  of reach instead (``park=True``: heads :data:`PARK_HEAD` up the peg's axis, walls
  :data:`PARK_WALL` below the hole, through per-world ``geom_pos``); on C MuJoCo both ways
  give the same physics (``tests/tasks/test_insertion_collide.py``).

The hand's pads sense only the peg (``sense="peg"``), the hand collides with itself
(``self_collision``, so fingers cannot pass through each other in a grasp) and with the peg,
hole and table. Gains default to the paper's insertion PD (P 3.0, D 0.1).

Collisions for speed (``collide``, :data:`COLLIDE`; ``InsertionConfig.collide``, measured in
``docs/benchmarks.md``, insertion physics): ``"all"`` is the scene above; ``"grasp"`` keeps every
contact the task can make and drops work that cannot make one:

* the unused shapes' walls are parked at the body level: each shape's walls sit on their own
  static child body ``hole/<shape>`` (the hole's frame) and :func:`select_shapes` zeroes the
  collision bits of the other shapes' wall bodies per simulation as well as of their geoms, so
  the broad phase drops them before the midphase walks their bounding volumes (one model for
  six shapes parks 49 to 78 of its 81 walls in every simulation). The heads stay on the peg
  body: five child bodies cost more in kinematics than parking them saved (measured), and
  a massless child body would change its contacts' impedance (``body_invweight0``);
* with the palm fixed (not with ``InsertionConfig.hand_lift``) and too high for any finger to
  reach the hole (:func:`hand_clearance` ≥ :data:`HAND_MARGIN`), the hand does not collide
  with the table or the hole (its conaffinity loses bit 1; the peg's geoms carry
  :data:`PEG_BIT`, which the hand keeps). With the task's palm (0.30 m) and randomization
  (down 5 mm, roll and pitch 0.02 rad each: 0.028 rad) no hand geom's bounding box gets below
  0.125 m, 5.7 mm above the rim (0.119 m; the table's top is at 0.10 m).

Nothing else changes: hand–peg, peg–hole, peg–table and hand–hand pairs are those of ``"all"``.
"""

from __future__ import annotations

import functools
import math
from dataclasses import asdict, dataclass, field, fields
from typing import Sequence

import numpy as np

from copskin.robot import allegro
from copskin.robot.allegro import HAND_CONTYPE, compile_model
from copskin.robot.dynamics import HandDynamics
from copskin.robot.hand_data import JOINT_NAMES
from copskin.robot.spatial import quat_from_matrix, rot_y

from . import shapes as S

__all__ = ["InsertionSceneConfig", "build_scene", "hand_options", "add_objects", "compile_scene", "shape_mass_properties", "select_shapes",
           "park_offsets", "PARK_HEAD", "PARK_WALL",
           "palm_rotation", "SceneIds", "add_hand_lift", "LIFT_KP", "LIFT_KV", "COLLIDE", "PEG_BIT",
           "HAND_DEPTH", "HAND_RADIUS", "HAND_MARGIN", "hand_clearance", "exclude_hand_from_static"]

#: scene collision variants (module docstring): ``"all"`` as built before; ``"grasp"`` the
#: unused shapes parked at the body level and, with a fixed palm, no hand–table/hole pairs
COLLIDE = ("all", "grasp")
#: collision bit the peg's geoms carry in a ``"grasp"`` scene (the hand's conaffinity keeps it)
PEG_BIT = 4
#: how far (m) any point of a hand geom's bounding box gets below the palm frame's origin in
#: the top-down pose, over the joint ranges (measured: each finger on an 11⁴ grid of its joint
#: ranges, then refined by L-BFGS-B: 0.1502 m for index/middle/ring, 0.1635 m for the thumb's
#: tip shield); ``tests/tasks/test_insertion_collide.py`` samples it again
HAND_DEPTH = 0.164
#: the farthest (m) any point of a hand geom's bounding box gets from the palm frame's origin
#: (measured: 0.2239 m over 20 000 joint configurations, each joint uniform or at a limit)
HAND_RADIUS = 0.225
#: clearance (m) of :func:`hand_clearance` above which a ``"grasp"`` scene drops hand–table/hole pairs
HAND_MARGIN = 0.002


def palm_rotation() -> np.ndarray:
    """``R_WB`` of the nominal top-down hand: ``Ry(π/2)`` (palm +x → world −z, fingers +z → world +x)."""
    return rot_y(math.pi / 2)


@dataclass
class InsertionSceneConfig:
    """Scene options (SI units).

    Args:
        palm_pos: the palm frame's origin in the world (m).
        table_top: height of the table's top face (m); the hole's floor plate rests on it, so
            the hole floor is at ``table_top + FLOOR_THICKNESS`` and the rim ``HOLE_DEPTH`` above.
        hole_xy: the hole frame's nominal ``x, y`` (m); a task moves it per simulation to lie
            under each shape's stored grasp.
        timestep: physics step (s).
        kp, kv: PD gains of every joint (the paper's insertion values).
        self_collision: hand–hand collisions.
        peg_density: density of the peg for its mass properties (kg/m³; a task sets the mass).
        chamfer: height (m) of the heads' chamfered tips (:mod:`.shapes`; 0: straight prisms).
        lead_in: width (m) of the hole's funnel mouth (:mod:`.shapes`; 0: a plain hole).
    """

    palm_pos: Sequence[float] = (0.0, 0.0, 0.30)
    table_top: float = 0.10
    hole_xy: Sequence[float] = (0.0, 0.0)
    timestep: float = 0.005
    kp: float = 3.0
    kv: float = 0.1
    self_collision: bool = True
    peg_density: float = 400.0
    chamfer: float = S.CHAMFER_HEIGHT
    lead_in: float = 0.0

    def to_dict(self) -> dict:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, d: dict) -> "InsertionSceneConfig":
        bad = set(d) - {f.name for f in fields(cls)}
        if bad:
            raise ValueError(f"InsertionSceneConfig: unknown field(s) {sorted(bad)}")
        return cls(**d)

    @property
    def hole_floor(self) -> float:
        """World height of the hole's floor (m): where the peg frame's origin is when inserted."""
        return float(self.table_top) + S.FLOOR_THICKNESS


def hand_options(cfg: InsertionSceneConfig) -> dict:
    """The :class:`~copskin.robot.allegro.HandConfig` fields of the scene's hand (pose, sensing,
    self-collision); a task adds its timestep, gains and observed modules."""
    if len(tuple(cfg.palm_pos)) != 3:
        raise ValueError(f"InsertionSceneConfig palm_pos: expected 3 values, got {cfg.palm_pos}")
    if not float(cfg.palm_pos[2]) > cfg.table_top + 0.1:
        raise ValueError("InsertionSceneConfig palm_pos: expected the palm at least 0.1 m above table_top")
    return dict(base_pos=tuple(map(float, cfg.palm_pos)), base_quat=tuple(quat_from_matrix(palm_rotation())),
                sense="peg", self_collision=bool(cfg.self_collision))


def add_objects(spec, cfg: InsertionSceneConfig, shapes: Sequence[str] = S.SHAPES, collide: str = "all",
                palm_motion: tuple[float, float] | None = (0.0, 0.0)):
    """Add the table, the hole (walls of every shape) and the peg (every head) to a hand spec.

    ``collide``: one of :data:`COLLIDE` (module docstring). ``palm_motion``: ``(dz, tilt)``, how
    far a simulation may lower (m) and tilt (rad, the whole angle off the nominal orientation)
    the palm frame from ``cfg.palm_pos`` (a task's randomization), or ``None`` when the palm has
    a joint (``InsertionConfig.hand_lift``).
    With ``"grasp"``, the hand skips the table and the hole when :func:`hand_clearance` of
    that motion is at least :data:`HAND_MARGIN`; otherwise those pairs stay."""
    import mujoco

    if collide not in COLLIDE:
        raise ValueError(f"InsertionConfig collide: expected one of {COLLIDE}, got {collide!r}")
    spec.modelname = "allegro_insertion"
    hx, hy = map(float, cfg.hole_xy)
    split = collide == "grasp"
    spec.worldbody.add_geom(name="table", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.3, 0.3, 0.02],
                            pos=[hx, hy, float(cfg.table_top) - 0.02], rgba=(0.55, 0.45, 0.35, 1.0))
    S.add_hole(spec, shapes, pos=(hx, hy, cfg.hole_floor), shape_bodies=split, lead_in=float(cfg.lead_in))
    S.add_peg(spec, shapes, pos=(hx, hy, cfg.hole_floor + S.HOLE_DEPTH + 0.01), density=float(cfg.peg_density),
              chamfer=float(cfg.chamfer))
    spec.worldbody.add_camera(name="side", pos=[0.05, -0.45, 0.25], xyaxes=[1, 0, 0, 0, 0.3, 1])
    if split and palm_motion is not None and hand_clearance(cfg, *palm_motion) >= HAND_MARGIN:
        exclude_hand_from_static(spec)
    return spec


def hand_clearance(cfg: InsertionSceneConfig, dz: float = 0.0, tilt: float = 0.0) -> float:
    """Lower bound (m) of the height of every hand geom above the hole's rim (the highest
    static geometry: the table is lower), with the palm frame lowered by ``dz`` and tilted by
    ``tilt`` (rad) from ``cfg.palm_pos``: ``z_palm − dz − HAND_DEPTH − HAND_RADIUS·sin(tilt) −
    z_rim`` (:data:`HAND_DEPTH`, :data:`HAND_RADIUS`)."""
    if not (dz >= 0 and tilt >= 0):
        raise ValueError(f"hand_clearance dz, tilt: expected offsets >= 0, got {dz}, {tilt}")
    rim = cfg.hole_floor + S.HOLE_DEPTH
    return float(cfg.palm_pos[2]) - dz - HAND_DEPTH - HAND_RADIUS * math.sin(tilt) - rim


def exclude_hand_from_static(spec) -> int:
    """In place: the hand's geoms stop colliding with the table and the hole (their
    conaffinity loses bit 1, keeps the hand's own bit and gains :data:`PEG_BIT`), the peg's
    geoms gain :data:`PEG_BIT` in their contype, so hand–peg, hand–hand, peg–hole and
    peg–table pairs stay. Only for a fixed palm (module docstring). Returns how many hand
    geoms changed."""
    n = 0
    for g in spec.geoms:
        if g.contype & HAND_CONTYPE:
            g.conaffinity = (g.conaffinity & HAND_CONTYPE) | PEG_BIT
            n += 1
        elif g.name.startswith("peg/"):
            g.contype = g.contype | PEG_BIT
    if n == 0:
        raise ValueError("exclude_hand_from_static spec: expected a hand built by copskin.robot.allegro.build")
    return n


def build_scene(cfg: InsertionSceneConfig | None = None, shapes: Sequence[str] = S.SHAPES):
    """The scene as an ``MjSpec`` (see the module docstring) with all 18 modules sensed; the
    task builds the same scene on its own hand spec (:func:`hand_options`, :func:`add_objects`)."""
    cfg = cfg or InsertionSceneConfig()
    spec = allegro.build(timestep=float(cfg.timestep), dynamics=HandDynamics(kp=float(cfg.kp), kv=float(cfg.kv)),
                         **hand_options(cfg))
    return add_objects(spec, cfg, shapes)


def compile_scene(cfg: InsertionSceneConfig | None = None, shapes: Sequence[str] = S.SHAPES):
    """``(model, SceneIds)`` of :func:`build_scene`."""
    model = compile_model(build_scene(cfg, shapes))
    return model, SceneIds.of(model, shapes)


@dataclass(frozen=True)
class SceneIds:
    """Indices into the compiled model: the hand's qpos/dof addresses and actuators (hardware
    order), the peg's free joint, and each shape's head and wall geoms."""

    shapes: tuple
    hand_qpos: np.ndarray
    hand_dof: np.ndarray
    actuators: np.ndarray
    peg_body: int
    peg_qpos: int
    peg_dof: int
    palm_body: int
    hole_body: int
    head_geoms: dict = field(default_factory=dict)
    wall_geoms: dict = field(default_factory=dict)
    #: per shape, the walls' own body in a ``collide="grasp"`` scene (-1 otherwise)
    wall_bodies: dict = field(default_factory=dict)

    @classmethod
    def of(cls, model, shapes=S.SHAPES) -> "SceneIds":
        import mujoco

        jid = [model.joint(j).id for j in JOINT_NAMES]
        pj = model.joint("peg/free").id
        body = lambda n: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, n)  # noqa: E731
        return cls(shapes=tuple(shapes), hand_qpos=model.jnt_qposadr[jid].copy(), hand_dof=model.jnt_dofadr[jid].copy(),
                   actuators=np.array([model.actuator(j).id for j in JOINT_NAMES]),
                   peg_body=model.body("peg").id, peg_qpos=int(model.jnt_qposadr[pj]),
                   peg_dof=int(model.jnt_dofadr[pj]), palm_body=model.body("palm").id,
                   hole_body=model.body("hole").id,
                   head_geoms={s: model.geom(S.peg_geom_names(s)[0]).id for s in shapes},
                   wall_geoms={s: _wall_geoms(model, s) for s in shapes},
                   wall_bodies={s: body(f"hole/{s}") for s in shapes})


def _wall_geoms(model, shape: str) -> np.ndarray:
    """Ids of ``shape``'s wall geoms in the compiled ``model`` (:func:`~.shapes.hole_geom_names`:
    the boxes, then the lead-in's pieces where the model has them)."""
    import mujoco

    has_lead = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"hole/{shape}/lead0") >= 0
    names = S.hole_geom_names(shape) + (S.lead_in_geom_names(shape) if has_lead else ())
    return np.array([model.geom(g).id for g in names])


@functools.lru_cache(maxsize=None)
def shape_mass_properties(shape: str, density: float = 400.0,
                          chamfer: float = S.CHAMFER_HEIGHT) -> tuple[float, np.ndarray, np.ndarray]:
    """``(mass kg, ipos (3,) m, inertia (3,) kg·m²)`` of the peg with ``shape``'s head at ``density``,
    as MuJoCo computes them (head mesh + handle), in the peg frame. The head profiles are
    symmetric about ``x`` and ``y`` (or 3-fold), so the principal axes are the peg frame's
    (checked: the inertia frame is the identity)."""
    import mujoco

    spec = mujoco.MjSpec()
    spec.compiler.degree = False
    S.add_peg(spec, [shape], density=density, chamfer=chamfer)
    m = spec.compile()
    b = m.body("peg").id
    q = m.body_iquat[b]
    # principal axes along the frame's (any permutation/sign of them is fine for a diagonal)
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, q)
    R = R.reshape(3, 3)
    if not np.allclose(np.abs(R), np.round(np.abs(R)), atol=1e-6):
        raise ValueError(f"shape {shape!r}: principal axes are not the peg frame's")
    inertia = np.abs(R) @ m.body_inertia[b]  # permute back to the frame's axes
    return float(m.body_mass[b]), m.body_ipos[b].copy(), inertia


#: how far (m) :func:`select_shapes` with ``park=True`` moves an unused head from its place in
#: the peg frame (along the peg's axis, up the handle): it then stays 100 ± 0.04 m from the peg
#: frame's origin whatever the peg's orientation, while every other geom of the scene lies
#: within 1 m of the world origin (table ±0.3 m, hand within 0.23 m of the palm at 0.3 m; a
#: peg dropped 5 cm from the grasp ends its episode), so it cannot touch one
PARK_HEAD = 100.0
#: how far (m) ``park=True`` moves an unused wall below its place in the hole frame: 1000 m
#: below the table, so parked heads (at most ~101 m from the origin) never meet it; walls
#: never collide with each other, the floor or the table (all fixed to the world: MuJoCo's
#: and MuJoCo Warp's pair filters drop pairs of bodies without degrees of freedom)
PARK_WALL = 1000.0


def park_offsets(model, ids: SceneIds) -> dict[int, np.ndarray]:
    """``geom → geom_pos`` of each head and wall geom when its shape is not in play
    (:func:`select_shapes` with ``park=True``): heads :data:`PARK_HEAD` up the peg's axis,
    walls :data:`PARK_WALL` down their body's ``z`` (the hole frame's)."""
    out = {}
    for s in ids.shapes:
        out[int(ids.head_geoms[s])] = model.geom_pos[ids.head_geoms[s]] + (0.0, 0.0, PARK_HEAD)
        for g in ids.wall_geoms[s]:
            out[int(g)] = model.geom_pos[g] - (0.0, 0.0, PARK_WALL)
    return out


def select_shapes(batch, model, ids: SceneIds, shape_of_sim: Sequence[str], masses=None,
                  density: float = 400.0, chamfer: float = S.CHAMFER_HEIGHT, park: bool = False) -> None:
    """Per simulation, make ``shape_of_sim[i]``'s head and walls the collidable, visible ones and
    give the peg that shape's mass properties, scaled to ``masses[i]`` (kg; default: the
    shape's own mass at ``density``). Runs ``set_const`` (masses change the constants).

    How the other shapes' heads and walls leave play:

    * ``park=False`` (``mujoco.batch``): their ``geom_contype``/``geom_conaffinity`` become 0
      per simulation; in a ``collide="grasp"`` scene the other shapes' wall bodies lose their
      collision bits too (``body_contype``/``body_conaffinity``), so the broad phase drops them.
    * ``park=True`` (MuJoCo Warp, whose collision bits are one set for all worlds, fixed at
      ``put_model``): they keep their bits and are moved out of reach per simulation through
      ``geom_pos`` (:func:`park_offsets`: heads :data:`PARK_HEAD` up the peg's axis, walls
      :data:`PARK_WALL` below the hole), so they make no contact, and the shape in play makes
      exactly the contacts it makes with ``park=False`` (same geoms, same bits, same poses).
      The peg's mass properties are set explicitly, so a head's ``geom_pos`` does not change
      them. The active shape's geoms keep the compiled ``geom_pos``.
    """
    n = batch.nsim
    shape_of_sim = list(shape_of_sim)
    if len(shape_of_sim) != n:
        raise ValueError(f"select_shapes shape_of_sim: expected {n} shapes, got {len(shape_of_sim)}")
    for s in set(shape_of_sim):
        if s not in ids.shapes:
            raise ValueError(f"select_shapes shape_of_sim: {s!r} is not in the scene's shapes {ids.shapes}")
    if park:
        gpos, parked = batch.expand("geom_pos"), park_offsets(model, ids)
    else:
        contype, conaff = batch.expand("geom_contype"), batch.expand("geom_conaffinity")
        base_ct, base_ca = model.geom_contype, model.geom_conaffinity
        if any(ids.wall_bodies.get(s, -1) >= 0 for s in ids.shapes):
            bct, bca = batch.expand("body_contype"), batch.expand("body_conaffinity")
    rgba = batch.expand("geom_rgba")
    mass, ipos, inertia = batch.expand("body_mass"), batch.expand("body_ipos"), batch.expand("body_inertia")
    if masses is None:
        masses = [shape_mass_properties(s, density, chamfer)[0] for s in shape_of_sim]
    masses = np.broadcast_to(np.asarray(masses, dtype=float), (n,))
    if not np.all(np.isfinite(masses)) or np.any(masses <= 0):
        raise ValueError("select_shapes masses: expected positive masses (kg)")
    for s in ids.shapes:
        on = np.array([x == s for x in shape_of_sim])
        geoms = np.concatenate([[ids.head_geoms[s]], ids.wall_geoms[s]])
        for g in geoms:
            if park:
                gpos[:, g] = np.where(on[:, None], model.geom_pos[g], parked[int(g)])
            else:
                contype[:, g] = np.where(on, base_ct[g], 0)
                conaff[:, g] = np.where(on, base_ca[g], 0)
            rgba[:, g, 3] = np.where(on, model.geom_rgba[g, 3], 0.0)
        wb = ids.wall_bodies.get(s, -1)
        if wb >= 0 and not park:
            bct[:, wb] = np.where(on, model.body_contype[wb], 0)
            bca[:, wb] = np.where(on, model.body_conaffinity[wb], 0)
        if on.any():
            m0, c0, i0 = shape_mass_properties(s, density, chamfer)
            scale = masses[on] / m0
            mass[on, ids.peg_body] = masses[on]
            ipos[on, ids.peg_body] = c0
            inertia[on, ids.peg_body] = scale[:, None] * i0
    batch.expand("body_iquat")[:, ids.peg_body] = (1.0, 0.0, 0.0, 0.0)
    batch.set_const()


#: stiffness (N/m) and damping (N·s/m) of the optional hand lift's position servo
LIFT_KP, LIFT_KV = 5000.0, 150.0


def add_hand_lift(spec) -> None:
    """Give the palm a vertical slide joint ``palm/lift`` driven by a stiff position servo
    (actuator ``palm/lift``, control = the joint's set point in m). For scripted checks only
    (:mod:`.insertion_script`, ``InsertionConfig.hand_lift``): the hand's base then moves with a real velocity, so the pads'
    friction carries a held peg; the task's hand is fixed otherwise."""
    import mujoco

    palm = spec.body("palm")
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, np.asarray(palm.quat, dtype=float))
    axis = R.reshape(3, 3).T @ np.array([0.0, 0.0, 1.0])  # world z in the palm's own frame
    palm.add_joint(name="palm/lift", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=axis.tolist())
    spec.add_actuator(name="palm/lift", target="palm/lift", trntype=mujoco.mjtTrn.mjTRN_JOINT,
                      gaintype=mujoco.mjtGain.mjGAIN_FIXED, gainprm=[LIFT_KP] + [0.0] * 9,
                      biastype=mujoco.mjtBias.mjBIAS_AFFINE, biasprm=[0.0, -LIFT_KP, -LIFT_KV] + [0.0] * 7)
