"""The ball-balancing scene: the palm-up hand, a square plate on the four fingertips, a ball.

The plate is 12 cm square (50 g; the paper gives no size): its centre sits over the support
triangle's centroid, 2.4 cm from the fingers' line and 4.8 cm from the thumb tip, so a 9.6 cm
plate (stack.md's probe) would barely cover the tips.

Support pose. The plate must rest level on the four fingertips. :func:`solve_support_pose`
finds, by least squares over the 16 joint angles and a small pitch ``φ`` of the hand about
the world y axis, a pose in which

* the highest points of the four fingertips (support points of the tip geoms along the
  world vertical) lie at one height ``h`` (the plate's underside), within ~0.1 mm;
* on index, middle and ring the highest point belongs to the taxel-covered pad (the pad
  touches the plate, ≥ 2 mm above the tip's non-sensing back, so the pads still touch after
  the reset's ±0.05 rad joint offsets); the thumb may touch with
  its back — as in the paper, one fingertip has no taxels on the plate;
* index and ring tips are ≥ 7 cm apart across the hand and the thumb ≥ 6.5 cm from the
  finger line, so the support polygon is wide; every tip lies ≥ 1.2 cm inside the plate;
* the plate centre lies over the centroid of the support triangle index–ring–thumb (the
  middle tip sits on the index–ring line). The circle about that centroid inside the triangle
  has a radius of ≈ 2.4 cm: a load (the ball dominates: up to 0.25 kg against the plate's
  0.05 kg) outside the triangle tips a rigid plate over at once.

The solve takes ~20 s, so its result is stored (:data:`SUPPORT_Q`, :data:`SUPPORT_PITCH`);
:func:`support_check` verifies the stored pose (tests run it, and a slow test re-solves).

Hand: palm normal pointing up, fingers along world −x, tilted by ``φ`` (:func:`hand_quat`),
palm origin at height :data:`BASE_Z`. A floor at z = 0 catches dropped objects.

Balls (:data:`BALLS`): the training ball is a smooth sphere (radius 3.3 cm, the mass and
friction randomized by the task); the evaluation balls carry real masses and diameters
(ITF, MLB, FIH rules; the moon ball's are approximate) and plausible sliding and rolling
friction (rolling friction in MuJoCo is a length: ``c_rr · r``), simulated with ``condim=6``.
The moon ball's dents are not modelled (only a higher rolling resistance).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from copskin.robot import allegro
from copskin.robot.allegro import HAND_CONTYPE
from copskin.robot.hand_data import JOINT_LIMITS, JOINT_NAMES

__all__ = ["Ball", "BALLS", "SUPPORT_Q", "SUPPORT_PITCH", "BASE_Z", "PALM_UP", "hand_quat", "solve_support_pose",
           "support_check", "fingertip_tops", "build_balance_spec", "TIP_FINGERS",
           "limit_collisions_to_tips", "tip_collision_geoms"]

BASE_Z = 0.25
PALM_UP = (math.cos(-math.pi / 4), 0.0, math.sin(-math.pi / 4), 0.0)  # hand +x (palm normal) -> world +z
TIP_FINGERS = ("index", "middle", "ring", "thumb")

#: the stored support pose (hardware joint order, rad) and hand pitch (rad), from solve_support_pose()
SUPPORT_Q = np.array([-0.0639, 0.8308, 0.2904, -0.0621, 0.0, 0.7577, 0.3550, 0.0770,
                      0.0233, 0.7710, 0.3744, -0.0153, 1.3609, 0.3246, 1.0495, 0.1705])
SUPPORT_PITCH = 0.0806


@dataclass(frozen=True)
class Ball:
    """A ball: radius (m), mass (kg), sliding friction, rolling friction (m), condim."""

    name: str
    radius: float
    mass: float
    sliding: float
    rolling: float
    condim: int


BALLS: dict[str, Ball] = {
    # smooth training sphere; mass and sliding friction are randomized per episode by the task
    "train": Ball("train", 0.033, 0.15, 0.005, 0.0, 3),
    # ITF: 6.54-6.86 cm, 56.0-59.4 g; felt
    "tennis": Ball("tennis", 0.0335, 0.0577, 0.6, 0.02 * 0.0335, 6),
    # MLB: 9-9.25 in circumference (7.3-7.5 cm), 142-149 g; leather
    "baseball": Ball("baseball", 0.0369, 0.145, 0.5, 0.01 * 0.0369, 6),
    # moon ball (dented rubber toy ball), approximate: 6.5 cm, 45 g; high rolling resistance
    "moon": Ball("moon", 0.0325, 0.045, 0.8, 0.05 * 0.0325, 6),
    # FIH: 224-235 mm circumference (7.1-7.5 cm), 156-163 g; hard smooth plastic
    "field_hockey": Ball("field_hockey", 0.0365, 0.160, 0.3, 0.005 * 0.0365, 6),
}


def hand_quat(pitch: float = SUPPORT_PITCH) -> np.ndarray:
    """Palm-up base quaternion ``R_y(−φ) ⊗ PALM_UP`` (w, x, y, z)."""
    import mujoco

    tilt = np.array([math.cos(-pitch / 2), 0.0, math.sin(-pitch / 2), 0.0])
    out = np.zeros(4)
    mujoco.mju_mulQuat(out, tilt, np.asarray(PALM_UP, dtype=float))
    return out


def _tip_geoms(model) -> tuple[dict, dict]:
    pads = {f: [model.geom(f"pad/{f}_tip/0").id, model.geom(f"pad/{f}_tip/1").id] for f in TIP_FINGERS}
    others = {f: [model.geom(f"shield/{f}_tip").id, model.geom(f"{f}_link_3/box").id,
                  model.geom(f"{f}_link_2/box").id] for f in TIP_FINGERS}
    return pads, others


def support_point(model, data, g: int, u: np.ndarray) -> np.ndarray:
    """The point of geom ``g`` (ellipsoid or box) farthest along unit direction ``u`` (world)."""
    import mujoco

    R = data.geom_xmat[g].reshape(3, 3)
    c = data.geom_xpos[g]
    s = model.geom_size[g]
    if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_ELLIPSOID:
        v = R @ (s * s * (R.T @ u))
        return c + v / math.sqrt(float(u @ v))
    if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX:
        return c + R @ (np.sign(R.T @ u) * s)
    raise ValueError(f"support_point g: geom {g} is neither an ellipsoid nor a box")


def fingertip_tops(model, data, u=(0.0, 0.0, 1.0)) -> dict[str, tuple[np.ndarray, float, float]]:
    """Per finger ``(highest point, pad height, back height)`` along ``u`` after kinematics."""
    u = np.asarray(u, dtype=float)
    pads, others = _tip_geoms(model)
    out = {}
    for f in TIP_FINGERS:
        pp = [support_point(model, data, g, u) for g in pads[f]]
        po = [support_point(model, data, g, u) for g in others[f]]
        best = max(pp + po, key=lambda p: float(p @ u))
        out[f] = (best, max(float(p @ u) for p in pp), max(float(p @ u) for p in po))
    return out


def _hand_model(pitch: float):
    return allegro.build_model(base_pos=(0.0, 0.0, BASE_Z), base_quat=tuple(hand_quat(pitch)), taxel_sites=False)


def support_check(q=SUPPORT_Q, pitch: float = SUPPORT_PITCH, plate_half: float = 0.06) -> dict:
    """Geometry of the support pose: tip heights spread (m), the smallest pad-over-back margin
    of index/middle/ring (m), the support spans (m), the plate centre (x, y: the support
    triangle's centroid), the underside height (m) and ``inradius`` (m): the radius of the
    largest circle about that centre inside the support triangle."""
    import mujoco

    m = _hand_model(pitch)
    d = mujoco.MjData(m)
    d.qpos[:] = q
    mujoco.mj_kinematics(m, d)
    tops = fingertip_tops(m, d)
    z = np.array([tops[f][0][2] for f in TIP_FINGERS])
    xy = np.array([tops[f][0][:2] for f in TIP_FINGERS])
    fingers_xy = xy[:3].mean(0)
    centre = xy[[0, 2, 3]].mean(0)  # centroid of the support triangle index-ring-thumb
    tri = xy[[0, 2, 3]]
    def cross2(a, b):
        return float(a[0] * b[1] - a[1] * b[0])

    inradius = min(abs(cross2(tri[(k + 1) % 3] - tri[k], centre - tri[k]))
                   / float(np.linalg.norm(tri[(k + 1) % 3] - tri[k])) for k in range(3))
    return {"height_spread": float(z.max() - z.min()), "height": float(z.mean()), "inradius": inradius,
            "pad_margin": min(tops[f][1] - tops[f][2] for f in TIP_FINGERS[:3]),
            "finger_span": float(xy[0, 1] - xy[2, 1]), "thumb_span": float(xy[3, 0] - fingers_xy[0]),
            "centre": centre, "tips_xy": xy,
            "inside": float(np.max(np.abs(xy - centre)) - plate_half)}


def solve_support_pose(plate_half: float = 0.06, x0=None, verbose: bool = False, finger_span: float = 0.07,
                       thumb_span: float = 0.065, pad_margin: float = 2e-3):
    """Solve the support pose (module docstring). Returns ``(q (16,), pitch)``. ~30 s."""
    import mujoco
    from scipy.optimize import least_squares

    m = _hand_model(0.0)
    d = mujoco.MjData(m)
    lo = np.array([JOINT_LIMITS[j][0] for j in JOINT_NAMES])
    hi = np.array([JOINT_LIMITS[j][1] for j in JOINT_NAMES])
    guess = np.zeros(16)
    for f in range(3):
        guess[4 * f:4 * f + 4] = (0.0, 0.8, 0.4, 0.1)
    guess[12:] = (1.3, 0.3, 1.0, 0.0)
    margin = plate_half - 0.012

    def res(x):
        q, cx, cy, h, phi = x[:16], x[16], x[17], x[18], x[19]
        u = np.array([math.sin(phi), 0.0, math.cos(phi)])
        e1 = np.array([math.cos(phi), 0.0, -math.sin(phi)])
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        tops = fingertip_tops(m, d, u)
        r = []
        pts = {}
        for f in TIP_FINGERS:
            best, pad, back = tops[f]
            p = best if f == "thumb" else best - (float(best @ u) - pad) * u  # fingers: the pad's top
            pts[f] = np.array([p @ e1, p[1], p @ u])
            r.append((pts[f][2] - h) * 1e3)
            if f != "thumb":
                r.append(max(0.0, back - pad + pad_margin) * 1e4)
            r.append(max(0.0, abs(pts[f][0] - cx) - margin) * 1e3)
            r.append(max(0.0, abs(pts[f][1] - cy) - margin) * 1e3)
        r.append(max(0.0, finger_span - (pts["index"][1] - pts["ring"][1])) * 1e3)
        xf = np.mean([pts[f][0] for f in TIP_FINGERS[:3]])
        r.append(max(0.0, thumb_span - (pts["thumb"][0] - xf)) * 1e3)
        mid = np.mean([pts[f][:2] for f in ("index", "ring", "thumb")], 0)  # centroid of the support triangle
        r.extend((np.array([cx, cy]) - mid) * 300)
        r.extend((q - guess) * 0.1)
        r.append(phi)
        return np.array(r)

    x_init = np.r_[guess, -0.04, 0.0, 0.12 + BASE_Z, 0.0] if x0 is None else np.asarray(x0, dtype=float)
    lb = np.r_[lo, -0.2, -0.1, BASE_Z + 0.03, -0.3]
    ub = np.r_[hi, 0.1, 0.1, BASE_Z + 0.2, 0.3]
    sol = least_squares(res, x_init, bounds=(lb, ub), verbose=2 if verbose else 0)
    return sol.x[:16], float(sol.x[19])


def tip_collision_geoms(spec) -> list[str]:
    """Names of the hand geoms on the distal links of the four supporting fingers: the link
    boxes ``<f>_link_3/box``, the tip pads ``pad/<f>_tip[/k]`` and the shields ``shield/<f>_tip``."""
    keep = []
    for g in spec.geoms:
        if not g.contype & HAND_CONTYPE:
            continue
        n = g.name
        if any(n == f"{f}_link_3/box" or n.startswith(f"pad/{f}_tip") or n == f"shield/{f}_tip" for f in TIP_FINGERS):
            keep.append(n)
    return keep


def limit_collisions_to_tips(spec) -> int:
    """Switch off collisions of every hand geom except :func:`tip_collision_geoms` (contype and
    conaffinity 0), in place; returns how many geoms were switched off. The palm-up hand only
    touches the plate with its fingertips; the other 30-odd link and pad geoms only add
    broad-phase pairs (``docs/benchmarks.md``, balance physics)."""
    keep = set(tip_collision_geoms(spec))
    if len(keep) < 2 * len(TIP_FINGERS):
        raise ValueError(f"limit_collisions_to_tips spec: expected the tip geoms of {TIP_FINGERS}, found {sorted(keep)}")
    off = 0
    for g in spec.geoms:
        if g.contype & HAND_CONTYPE and g.name not in keep:
            g.contype, g.conaffinity = 0, 0
            off += 1
    return off


def build_balance_spec(hand_spec, ball: Ball, plate_half: float, plate_half_thickness: float, plate_mass: float):
    """Add floor, plate and ball to ``hand_spec`` (an ``MjSpec`` of the palm-up hand).

    Bodies ``plate`` and ``ball`` with free joints of the same names, geoms ``plate`` (box) and
    ``ball`` (sphere); initial poses are placeholders (the task writes them at every reset)."""
    import mujoco

    spec = hand_spec
    spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0.5, 0.5, 0.01],
                            rgba=[0.85, 0.85, 0.8, 1.0])
    plate = spec.worldbody.add_body(name="plate", pos=[-0.055, 0.0, BASE_Z + 0.13])
    plate.add_freejoint(name="plate")
    plate.add_geom(name="plate", type=mujoco.mjtGeom.mjGEOM_BOX,
                   size=[plate_half, plate_half, plate_half_thickness], mass=plate_mass,
                   friction=[0.005, 0.005, 0.0001], rgba=[0.8, 0.8, 0.9, 0.9])
    b = spec.worldbody.add_body(name="ball", pos=[-0.055, 0.0, BASE_Z + 0.2])
    b.add_freejoint(name="ball")
    b.add_geom(name="ball", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[ball.radius, 0, 0], mass=ball.mass,
               friction=[ball.sliding, 0.005, ball.rolling], condim=ball.condim, rgba=[0.9, 0.75, 0.1, 1.0])
    return spec
