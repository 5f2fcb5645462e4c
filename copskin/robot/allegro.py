"""The right Allegro hand with XELA uSkin modules, generated as a ``mujoco.MjSpec``.

:func:`build` returns a spec that a task extends with its objects (then :func:`compile_model`).
Everything comes from :mod:`.hand_data` (hardware.md §1–2) and :mod:`.pads`; no model file.

Structure (names as in DESIGN.md):

* bodies ``palm`` → ``<finger>_link_0..3`` (``thumb_link_0..3`` = Allegro link_12..15); each
  link carries an explicit mass (with skins) and the inertia of a uniform box of its size;
* joints ``index_0 .. thumb_3`` (hinges, limited), one PD position actuator each, same name;
* per XELA module a massless child body ``pad/<module>`` at the module frame ``S`` holding the
  pad geom(s) (``pad/<module>``, or ``pad/<module>/0``, ``/1`` for a curved tip), the site
  ``module/<module>`` (the frame ``S``) and the taxel sites ``taxel/<module>/<k>`` at the
  tactile core's taxel positions and rotations (``copskin.tactile.xela.allegro_right()``);
  a curved tip's back (no taxels) is a non-sensing box ``shield/<module>`` on the link;
* sites ``fingertip/<finger>`` at the published fingertip centres;
* one contact sensor ``contact/<module>`` per module, ``reduce="netforce"``,
  ``data="found force pos"`` (7 values), slot 1 the touching object (``HandConfig.sense``:
  any geom if None, else the subtree of that body), slot 2 the pad body: the force is the one
  acting on the pad, in the world frame, and ``pos`` the force-weighted contact centroid.

Collision filtering: hand geoms have ``contype = 2``; ``conaffinity = 1`` (touch the world and
any object with default bits) or ``3`` with ``self_collision`` (hand touches hand; adjacent
links are filtered by MuJoCo, pad bodies count as their link). The spec uses radians
(``compiler.degree = False``) and the ``implicitfast`` integrator.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any, Sequence

import numpy as np

from .dynamics import HandDynamics
from .hand_data import (FINGER_BASES, FINGERS, HAND_CONTYPE, JOINT_AXES, JOINT_LIMITS, LINK_BOX, LINK_MASSES,
                        LINK_OFFSETS, MODULE_ORDER, MODULE_PLACEMENTS, PALM_BOX, PALM_MASS,
                        TIP_OFFSET, joint_name, link_name)
from .pads import PAD_GEOMS, TIP_SHIELD
from .spatial import quat_from_matrix

__all__ = ["HandConfig", "build", "compile_model", "build_model", "module_names", "pad_geom_names",
           "set_sensed_body", "HAND_CONTYPE", "CONTACT_DATA", "CONTACT_DIM"]

#: the contact sensors' data fields and their sizes, in sensordata order
CONTACT_DATA = ("found", "force", "pos")
CONTACT_DIM = 7

_LINK_RGBA = (0.42, 0.42, 0.45, 1.0)
_PAD_RGBA = {"patch4x4": (0.15, 0.55, 0.85, 1.0), "palm4x6": (0.2, 0.7, 0.45, 1.0),
             "tip": (0.95, 0.6, 0.15, 1.0)}


def module_names() -> tuple[str, ...]:
    """The 18 canonical module names, in the tactile core's order."""
    return MODULE_ORDER


def pad_geom_names(module: str) -> tuple[str, ...]:
    """Names of the pad geom(s) of ``module``."""
    kind = MODULE_PLACEMENTS[module].kind
    n = len(PAD_GEOMS[kind])
    return (f"pad/{module}",) if n == 1 else tuple(f"pad/{module}/{i}" for i in range(n))


@dataclass
class HandConfig:
    """Options of :func:`build`.

    Args:
        base_pos, base_quat: the palm frame in the world (m; quaternion w, x, y, z).
        timestep: simulation step (s).
        dynamics: actuator and joint parameters (:class:`~copskin.robot.dynamics.HandDynamics`).
        sense: what the pads report: ``None`` any contact partner, or a body name whose
            subtree is the sensed object (it may be added to the spec after :func:`build`).
        self_collision: whether hand geoms collide with each other (and so pads sense the hand).
        taxel_sites: add the 368 ``taxel/<module>/<k>`` sites (needs ``copskin.tactile.xela``);
            ``None`` adds them when that module is available.
        modules: the modules that get a contact sensor (default all 18; pads exist for all).
        pad_friction: MuJoCo friction (sliding, torsional, rolling) of the pads and links.
        gravity: the world's gravity vector (m/s²).
        cone, impratio: MuJoCo's friction cone (``"elliptic"`` or ``"pyramidal"``) and
            friction-to-normal impedance ratio. Elliptic with impratio 10 (MuJoCo's advice for
            manipulation) cuts the creep of a held object 16× against pyramidal / 1 (measured:
            a box pushed at 47 % of its friction limit crept 0.5 mm instead of 8 mm in 0.5 s).
    """

    base_pos: Sequence[float] = (0.0, 0.0, 0.0)
    base_quat: Sequence[float] = (1.0, 0.0, 0.0, 0.0)
    timestep: float = 0.005
    dynamics: HandDynamics = field(default_factory=HandDynamics)
    sense: str | None = None
    self_collision: bool = False
    taxel_sites: bool | None = None
    modules: Sequence[str] | None = None
    pad_friction: Sequence[float] = (1.0, 0.005, 0.0001)
    gravity: Sequence[float] = (0.0, 0.0, -9.81)
    cone: str = "elliptic"
    impratio: float = 10.0

    def to_dict(self) -> dict:
        """Plain data (lists, floats, strings) for YAML; :meth:`from_dict` reads it back."""
        d = asdict(self)
        for k, v in list(d.items()):
            if isinstance(v, tuple):
                d[k] = list(v)
        d["dynamics"] = {k: (list(v) if isinstance(v, (tuple, list, np.ndarray)) else v)
                         for k, v in asdict(self.dynamics).items()}
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "HandConfig":
        known = {f.name for f in fields(cls)}
        bad = set(d) - known
        if bad:
            raise ValueError(f"HandConfig: unknown field(s) {sorted(bad)}")
        d = dict(d)
        if isinstance(d.get("dynamics"), dict):
            d["dynamics"] = HandDynamics(**d["dynamics"])
        return cls(**d)

    def validate(self) -> None:
        if not (self.timestep > 0 and math.isfinite(self.timestep)):
            raise ValueError(f"HandConfig timestep: expected a positive step in seconds, got {self.timestep}")
        if len(tuple(self.base_pos)) != 3:
            raise ValueError(f"HandConfig base_pos: expected 3 values, got {self.base_pos}")
        q = np.asarray(self.base_quat, dtype=float)
        if q.shape != (4,) or not np.isfinite(q).all() or np.linalg.norm(q) < 1e-9:
            raise ValueError(f"HandConfig base_quat: expected a nonzero quaternion (w, x, y, z), got {self.base_quat}")
        if self.modules is not None:
            bad = [m for m in self.modules if m not in MODULE_PLACEMENTS]
            if bad:
                raise ValueError(f"HandConfig modules: unknown module(s) {bad}; expected names from {MODULE_ORDER}")
        if self.cone not in ("elliptic", "pyramidal"):
            raise ValueError(f"HandConfig cone: expected 'elliptic' or 'pyramidal', got {self.cone!r}")
        if not (self.impratio >= 1 and math.isfinite(self.impratio)):
            raise ValueError(f"HandConfig impratio: expected a finite ratio >= 1, got {self.impratio}")
        if len(tuple(self.pad_friction)) != 3:
            raise ValueError(f"HandConfig pad_friction: expected 3 values, got {self.pad_friction}")
        self.dynamics.per_joint()


def _box_inertia(mass: float, half: np.ndarray) -> np.ndarray:
    a, b, c = 2 * half
    return mass / 12.0 * np.array([b * b + c * c, a * a + c * c, a * a + b * b])


def _load_arrays(want: bool | None):
    if want is False:
        return None
    try:
        from copskin.tactile.xela import allegro_right
    except ImportError:
        if want:
            raise ImportError("HandConfig taxel_sites=True needs copskin.tactile.xela (allegro_right)")
        return None
    return allegro_right()


def _add_pad_body(spec, parent, module: str, arrays, cfg: HandConfig, hand_geom) -> None:
    import mujoco

    pl = MODULE_PLACEMENTS[module]
    body = parent.add_body(name=f"pad/{module}", pos=pl.pos.tolist(), quat=quat_from_matrix(pl.rotation).tolist())
    geoms = PAD_GEOMS[pl.kind]
    for name, g in zip(pad_geom_names(module), geoms):
        gtype = mujoco.mjtGeom.mjGEOM_BOX if g.kind == "box" else mujoco.mjtGeom.mjGEOM_ELLIPSOID
        hand_geom(body.add_geom(name=name, type=gtype, size=g.size.tolist(), pos=g.pos.tolist(),
                                rgba=_PAD_RGBA[pl.kind], density=0.0))
    if pl.kind == "tip":
        # the non-sensing back of the tip belongs to the link, not to the pad body the sensor matches
        hand_geom(parent.add_geom(name=f"shield/{module}", type=mujoco.mjtGeom.mjGEOM_BOX,
                                  size=TIP_SHIELD.size.tolist(), pos=(pl.pos + pl.rotation @ TIP_SHIELD.pos).tolist(),
                                  quat=quat_from_matrix(pl.rotation).tolist(), rgba=_LINK_RGBA, density=0.0))
    body.add_site(name=f"module/{module}", size=[0.001, 0.001, 0.001], group=4, rgba=(1, 0, 0, 1))
    if arrays is not None:
        arr = arrays[module]
        for k in range(arr.num_taxels):
            body.add_site(name=f"taxel/{module}/{k}", pos=arr.positions_np[k].tolist(),
                          quat=quat_from_matrix(arr.rotations_np[k]).tolist(), size=[0.0008, 0.0008, 0.0008],
                          group=5, rgba=(0.9, 0.9, 0.9, 1))


def build(config: HandConfig | None = None, **overrides: Any):
    """Build the hand as a ``mujoco.MjSpec`` (see the module docstring for its contents).

    ``overrides`` replace fields of ``config`` (``build(sense="ball")``). Returns the spec;
    compile it with :func:`compile_model` after adding a task's objects.
    """
    import mujoco

    cfg = replace(config or HandConfig(), **overrides)
    cfg.validate()
    dyn = cfg.dynamics.per_joint()
    arrays = _load_arrays(cfg.taxel_sites)
    spec = mujoco.MjSpec()
    spec.modelname = "allegro_right_xela"
    spec.compiler.degree = False
    spec.compiler.autolimits = True
    spec.option.timestep = float(cfg.timestep)
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.gravity = list(map(float, cfg.gravity))
    spec.option.cone = (mujoco.mjtCone.mjCONE_ELLIPTIC if cfg.cone == "elliptic" else mujoco.mjtCone.mjCONE_PYRAMIDAL)
    spec.option.impratio = float(cfg.impratio)
    affinity = 1 | (HAND_CONTYPE if cfg.self_collision else 0)
    friction = list(map(float, cfg.pad_friction))

    def hand_geom(g):
        g.contype, g.conaffinity, g.friction = HAND_CONTYPE, affinity, friction
        return g

    palm = spec.worldbody.add_body(name="palm", pos=list(map(float, cfg.base_pos)),
                                   quat=list(map(float, cfg.base_quat)))
    palm.explicitinertial = True
    palm.mass, palm.ipos, palm.inertia = PALM_MASS, PALM_BOX[0].tolist(), _box_inertia(PALM_MASS, PALM_BOX[1]).tolist()
    hand_geom(palm.add_geom(name="palm/box", type=mujoco.mjtGeom.mjGEOM_BOX, size=PALM_BOX[1].tolist(),
                            pos=PALM_BOX[0].tolist(), rgba=_LINK_RGBA))
    by_link: dict[str, list[str]] = {}
    for m in MODULE_ORDER:
        by_link.setdefault(MODULE_PLACEMENTS[m].link, []).append(m)
    for m in by_link.get("palm", []):
        _add_pad_body(spec, palm, m, arrays, cfg, hand_geom)

    for f in FINGERS:
        parent = palm
        base_pos, base_rot = FINGER_BASES[f]
        for k in range(4):
            name = link_name(f, k)
            if k == 0:
                pos, quat = base_pos.tolist(), quat_from_matrix(base_rot).tolist()
            else:
                pos, quat = LINK_OFFSETS[f][k - 1].tolist(), [1.0, 0.0, 0.0, 0.0]
            body = parent.add_body(name=name, pos=pos, quat=quat)
            centre, half = LINK_BOX[f][k]
            mass = LINK_MASSES[f][k]
            body.explicitinertial = True
            body.mass, body.ipos, body.inertia = mass, centre.tolist(), _box_inertia(mass, half).tolist()
            j = joint_name(f, k)
            ji = 4 * FINGERS.index(f) + k
            body.add_joint(name=j, type=mujoco.mjtJoint.mjJNT_HINGE, axis=list(JOINT_AXES[f][k]),
                           range=list(JOINT_LIMITS[j]), limited=mujoco.mjtLimited.mjLIMITED_TRUE,
                           damping=float(dyn["damping"][ji]), armature=float(dyn["armature"][ji]),
                           frictionloss=float(dyn["frictionloss"][ji]))
            hand_geom(body.add_geom(name=f"{name}/box", type=mujoco.mjtGeom.mjGEOM_BOX, size=half.tolist(),
                                    pos=centre.tolist(), rgba=_LINK_RGBA))
            for m in by_link.get(name, []):
                _add_pad_body(spec, body, m, arrays, cfg, hand_geom)
            if k == 3:
                body.add_site(name=f"fingertip/{f}", pos=TIP_OFFSET[f].tolist(), size=[0.002, 0.002, 0.002],
                              group=4, rgba=(1, 1, 0, 1))
            parent = body

    if cfg.self_collision:
        # the palm is welded to the world, where MuJoCo's parent filter does not apply: exclude
        # the links that meet it at the finger bases (and the thumb's base links)
        for b in [link_name(f, 0) for f in FINGERS] + [link_name("thumb", 1)]:
            spec.add_exclude(bodyname1="palm", bodyname2=b)

    for ji, j in enumerate(_joint_order()):
        kp, kv, tmax = float(dyn["kp"][ji]), float(dyn["kv"][ji]), float(dyn["torque_limit"][ji])
        spec.add_actuator(name=j, target=j, trntype=mujoco.mjtTrn.mjTRN_JOINT,
                          gaintype=mujoco.mjtGain.mjGAIN_FIXED, gainprm=[kp] + [0.0] * 9,
                          biastype=mujoco.mjtBias.mjBIAS_AFFINE, biasprm=[0.0, -kp, -kv] + [0.0] * 7,
                          ctrllimited=mujoco.mjtLimited.mjLIMITED_TRUE, ctrlrange=list(JOINT_LIMITS[j]),
                          forcelimited=mujoco.mjtLimited.mjLIMITED_TRUE, forcerange=[-tmax, tmax])

    for m in (cfg.modules if cfg.modules is not None else MODULE_ORDER):
        s = spec.add_sensor(name=f"contact/{m}", type=mujoco.mjtSensor.mjSENS_CONTACT,
                            reftype=mujoco.mjtObj.mjOBJ_BODY, refname=f"pad/{m}")
        s.intprm = [1 | 2 | 16, 3, 1]  # data: found | force | pos; reduce: netforce; num 1
        _set_slot1(s, cfg.sense)
    return spec


def _joint_order() -> tuple[str, ...]:
    return tuple(joint_name(f, k) for f in FINGERS for k in range(4))


def _set_slot1(sensor, body: str | None) -> None:
    import mujoco

    if body is None:
        sensor.objtype, sensor.objname = mujoco.mjtObj.mjOBJ_UNKNOWN, ""
    else:
        sensor.objtype, sensor.objname = mujoco.mjtObj.mjOBJ_XBODY, str(body)


def set_sensed_body(spec, body: str | None) -> None:
    """Make every ``contact/<module>`` sensor of ``spec`` report only contacts with the subtree
    of ``body`` (or with anything, if ``None``)."""
    n = 0
    for s in spec.sensors:
        if s.name.startswith("contact/"):
            _set_slot1(s, body)
            n += 1
    if n == 0:
        raise ValueError("set_sensed_body spec: expected a hand spec with contact/<module> sensors")


def compile_model(spec):
    """Compile ``spec`` into an ``MjModel``; raises ``ValueError`` with MuJoCo's message."""
    try:
        return spec.compile()
    except Exception as exc:  # mujoco raises ValueError / mujoco.FatalError
        raise ValueError(f"compile_model spec: MuJoCo could not compile the hand model: {exc}") from exc


def build_model(config: HandConfig | None = None, **overrides: Any):
    """``compile_model(build(config, **overrides))``: the hand alone as an ``MjModel``."""
    return compile_model(build(config, **overrides))
