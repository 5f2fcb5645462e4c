"""A probe that presses any XELA pad with a known force: for checks, the demo and figures.

Scene: the hand (gravity off, stiff PD hold) plus a body ``probe`` on a slide joint
``probe/slide`` along its own ``+z``, carrying a sphere ``probe/tip`` and driven by a motor
``probe/force`` (control = force in N along ``+z``). A press on module ``m`` at a point ``p_S``
of its pad with inward normal ``n_S`` places the probe body, per simulation, on the line
``p_W − s n_W`` (``s`` = radius + gap) with its ``+z`` along ``n_W``; once the probe rests on
the pad, the force on the pad is the applied force ``F n_W`` (quasi-static balance of the
probe; the slide carries only force components across the line) and the contact point is
``p_W``. Per-simulation poses use ``Batch.expand("body_pos" | "body_quat")``, so one batch
presses many modules at once.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from copskin.robot.allegro import HandConfig, build, compile_model
from copskin.robot.dynamics import HandDynamics
from copskin.robot.hand_data import JOINT_LIMITS, JOINT_NAMES, MODULE_PLACEMENTS
from copskin.robot.pads import PAD_GEOMS
from copskin.robot.spatial import quat_from_matrix
from copskin.sim.contact import SimCoP

__all__ = ["ProbeConfig", "probe_spec", "pad_point", "Press", "plan_presses", "PressResult", "press", "HOLD_POSE"]

#: a pose inside all joint limits, fingers slightly flexed, thumb opposed (rad)
HOLD_POSE = np.array([0.0, 0.3, 0.3, 0.3] * 3 + [0.6, 0.3, 0.3, 0.3])


@dataclass
class ProbeConfig:
    """Probe scene options: sphere radius (m), mass (kg), slide damping (N·s/m), start gap (m),
    and the hand's holding gains (stiff, so that the pad barely moves under the press)."""

    radius: float = 0.004
    mass: float = 0.2
    damping: float = 4.0
    gap: float = 0.002
    hold: HandDynamics = field(default_factory=lambda: HandDynamics(kp=200.0, kv=2.0, torque_limit=5.0))
    timestep: float = 0.002


def probe_spec(cfg: ProbeConfig | None = None, **hand_overrides):
    """The hand plus the probe as an ``MjSpec`` (gravity off)."""
    import mujoco

    cfg = cfg or ProbeConfig()
    if not (cfg.radius > 0 and cfg.mass > 0 and cfg.gap >= 0):
        raise ValueError(f"ProbeConfig: expected radius > 0, mass > 0, gap >= 0, got {cfg}")
    hc = HandConfig(gravity=(0.0, 0.0, 0.0), dynamics=cfg.hold, timestep=cfg.timestep)
    spec = build(hc, **hand_overrides)
    body = spec.worldbody.add_body(name="probe", pos=[0.3, 0.0, 0.0])
    body.add_joint(name="probe/slide", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[0, 0, 1], damping=cfg.damping)
    body.add_geom(name="probe/tip", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[cfg.radius, 0, 0],
                  mass=cfg.mass, rgba=(0.9, 0.1, 0.1, 1.0))
    spec.add_actuator(name="probe/force", target="probe/slide", trntype=mujoco.mjtTrn.mjTRN_JOINT,
                      gaintype=mujoco.mjtGain.mjGAIN_FIXED, gainprm=[1.0] + [0.0] * 9,
                      ctrllimited=mujoco.mjtLimited.mjLIMITED_TRUE, ctrlrange=[-50.0, 50.0])
    return spec


def pad_point(module: str, u: float = 0.0, v: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """A point on the pad's sensing surface and its inward normal, in the module frame ``S``.

    Flat pads: ``(u, v) ∈ [−1, 1]²`` spans the taxel grid's extent on the top face (0 = the
    grid's centre); normal ``(0, 0, −1)``. Curved tip: on the outer ellipsoid ``E1`` (exact
    pad geometry), ``u`` the angle (rad) around the finger from the palmar front toward ``+x``,
    ``v`` the angle toward the tip; ``u = v = 0`` is the front of the pad at ``y = y0``.
    """
    kind = MODULE_PLACEMENTS[module].kind
    g = PAD_GEOMS[kind][0]
    if kind == "tip":
        d = np.array([np.sin(u) * np.cos(v), np.sin(v), np.cos(u) * np.cos(v)])
        p = g.pos + g.size * d
        n = -(d / g.size)
        return p, n / np.linalg.norm(n)
    if not (abs(u) <= 1 and abs(v) <= 1):
        raise ValueError(f"pad_point u, v: expected values in [-1, 1] on a flat pad, got ({u}, {v})")
    # the pads reach half a pitch (patch) or 0.36 pitch (palm) beyond the outer taxels
    margin = 0.5 * np.array([4.6667e-3] * 2) if kind == "patch4x4" else 0.36 * np.array([7.24e-3, 7.17e-3])
    span = g.size[:2] - margin
    p = np.array([g.pos[0] + u * span[0], g.pos[1] + v * span[1], g.pos[2] + g.size[2]])
    return p, np.array([0.0, 0.0, -1.0])


@dataclass(frozen=True)
class Press:
    """One planned press: world point ``p_w`` on the pad, inward normal ``n_w``, the probe body
    pose (``pos``, ``quat``), the point in ``S`` (``p_s``), the module and the force (N)."""

    module: str
    force: float
    p_s: np.ndarray
    p_w: np.ndarray
    n_w: np.ndarray
    pos: np.ndarray
    quat: np.ndarray


def plan_presses(model, targets, qpos_hand=HOLD_POSE, cfg: ProbeConfig | None = None) -> list[Press]:
    """Probe poses for ``targets`` = ``[(module, u, v, force N), ...]`` with the hand at
    ``qpos_hand`` (16 joint angles, hardware order, clipped to the limits).

    A target may also give the point and inward normal in the module frame directly,
    ``(module, point_s (3,), normal_s (3,), force)``, e.g. to press off the pad."""
    import mujoco

    cfg = cfg or ProbeConfig()
    data = mujoco.MjData(model)
    q = np.clip(np.asarray(qpos_hand, float), [JOINT_LIMITS[j][0] for j in JOINT_NAMES],
                [JOINT_LIMITS[j][1] for j in JOINT_NAMES])
    for j, val in zip(JOINT_NAMES, q):
        data.qpos[model.jnt_qposadr[model.joint(j).id]] = val
    mujoco.mj_kinematics(model, data)
    out = []
    for module, u, v, force in targets:
        if np.ndim(u) == 1:
            p_s, n_s = np.asarray(u, float), np.asarray(v, float) / np.linalg.norm(v)
        else:
            p_s, n_s = pad_point(module, u, v)
        site = data.site(f"module/{module}")
        R = site.xmat.reshape(3, 3)
        p_w = site.xpos + R @ p_s
        n_w = R @ n_s
        # probe frame: +z along the inward normal, the sphere centre radius + gap before the pad
        z = n_w / np.linalg.norm(n_w)
        ref = np.array([1.0, 0, 0]) if abs(z[0]) < 0.9 else np.array([0, 1.0, 0])
        x = ref - z * (ref @ z)
        x /= np.linalg.norm(x)
        Rp = np.stack([x, np.cross(z, x), z], axis=1)
        pos = p_w - (cfg.radius + cfg.gap) * z
        out.append(Press(module, float(force), p_s, p_w, z, pos, quat_from_matrix(Rp)))
    return out


@dataclass(frozen=True)
class PressResult:
    """Presses and what the sensors read: ``contact`` is a :class:`~copskin.sim.contact.SimContact`
    over ``(len(presses), M)``; ``modules`` its module order; ``batch`` the finished batch."""

    model: object
    presses: list
    contact: object
    modules: tuple
    batch: object

    def row(self, i: int) -> dict:
        """Force and point errors of press ``i``: applied vs sensed (full 3D) on its module.

        ``force_err_pct = 100 ‖f_sim − F n‖ / F`` in the world frame; ``point_err_mm`` the
        distance between the sensed point and the planned contact point, in ``S``."""
        p = self.presses[i]
        k = self.modules.index(p.module)
        c = self.contact
        f_sim = c.force_w[i, k]
        others = int(c.active[i].sum() - c.active[i, k])
        active = bool(c.active[i, k])
        return dict(module=p.module, applied_N=p.force, sim_N=float(np.linalg.norm(f_sim)),
                    force_err_pct=(float(100 * np.linalg.norm(f_sim - p.force * p.n_w) / p.force)
                                   if p.force > 0 else None),
                    point_err_mm=float(1e3 * np.linalg.norm(c.point[i, k] - p.p_s)) if active else None,
                    active=active, other_active=others)


def press(targets, qpos_hand=HOLD_POSE, cfg: ProbeConfig | None = None, duration: float = 0.6,
          nthread: int = 1, normal_only: bool = False, spec=None) -> PressResult:
    """Run one ``mujoco.batch`` simulation per target ``(module, u, v, force N)`` (see
    :func:`pad_point`) and read the sensors once the probes rest (``duration`` s).

    A target with force 0 keeps the probe ``gap`` away from the pad (a no-contact check)."""
    import mujoco
    import mujoco.batch

    cfg = cfg or ProbeConfig()
    model = compile_model(spec if spec is not None else probe_spec(cfg))
    presses = plan_presses(model, targets, qpos_hand, cfg)
    n = len(presses)
    if n == 0:
        raise ValueError("press targets: expected at least one (module, u, v, force) target")
    batch = mujoco.batch.Batch(model, n, nthread)
    pid = model.body("probe").id
    batch.expand("body_pos")[:, pid] = np.stack([p.pos for p in presses])
    batch.expand("body_quat")[:, pid] = np.stack([p.quat for p in presses])
    reader = SimCoP(model, normal_only=normal_only)
    reader.bind_batch(batch)
    qpos, ctrl = batch.bind("qpos"), batch.bind("ctrl")
    batch.reset()
    adr = [model.jnt_qposadr[model.joint(j).id] for j in JOINT_NAMES]
    act = [model.actuator(j).id for j in JOINT_NAMES]
    q = np.clip(np.asarray(qpos_hand, float), [JOINT_LIMITS[j][0] for j in JOINT_NAMES],
                [JOINT_LIMITS[j][1] for j in JOINT_NAMES])
    qpos[:, adr] = q
    ctrl[:, act] = q
    ctrl[:, model.actuator("probe/force").id] = [p.force for p in presses]
    batch.forward()
    batch.step(nstep=max(1, int(round(duration / model.opt.timestep))), stage=mujoco.mjtStage.mjSTAGE_ACC)
    return PressResult(model, presses, reader.from_batch(batch), reader.modules, batch)
