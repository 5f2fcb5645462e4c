"""The insertion grasp: found once by search, held by contact and friction only, stored per shape.

Binding decision (paper_spec.md): no weld, no equality constraint, no hidden force on the peg.
The grasp is a set of joint *targets* for the PD servos; the peg hangs between the pads.

Search (:func:`find_grasp`, run once by ``python -m copskin.cli.tools.grasps``):

1. *Candidates*: the thumb's joints are drawn around a seed pose; a point of its tip pad
   (:func:`copskin.sim.probe.pad_point`) whose inward normal has a horizontal part ``n_h``
   fixes the handle's axis at ``a = p_thumb − (r + g) n_h`` (``r`` the handle radius, ``g`` a
   1 mm gap); index, middle and ring tips are solved by IK (:mod:`.grasp_ik`) to points of the
   handle's surface on the far side, at angles ``±α`` and ``0`` around ``−n_h``; fingers that
   cannot reach within 1.5 mm stay curled away. The peg hangs with its axis vertical, its
   handle touched ``h`` above the head's bottom (``h ~ U(45, 65) mm``).
2. *Squeeze*: each touching finger's target moves its pad ``s ~ U(10, 30) mm`` toward the axis,
   to first order: ``Δq = J⁺ (−s d)`` with ``J`` the pad point's Jacobian (3 × 4) and ``d`` the
   direction from the axis to the pad. The servo error then presses the pad on the handle.
3. *Physics*: all candidates run on ``mujoco.batch`` in the insertion scene (hole and table
   moved out of reach) under the *worst case* of the paper's randomization: peg mass 0.04 kg,
   peg–hand friction 0.2 (see :mod:`.insertion` on friction), P × 0.8, D × 0.7. Gravity is off
   for the first 0.3 s (the fingers close on the floating peg), then on for 2.2 s. Score:
   peg drift relative to the palm over the last 2 s, its tilt, and the distance of the head's
   bottom from the nominal start height; candidates held by fewer than three pads are dropped.
   The best is refined by a second, local round around it.
4. *Stored*: targets, the settled joint angles and the peg pose in the palm frame ``B`` after
   the 2 s hold (``copskin/tasks/data/insertion_grasps.yaml``). A task restores that state at
   reset; :func:`verify_grasp` replays it from scratch.

The handle is a cylinder on the peg's axis, so a yaw of the peg about its own axis leaves
every contact where it was: the reset's peg yaw U(0, 2π) needs no new grasp.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from copskin.io.configs import plain
from copskin.io.files import atomic_write_text
from copskin.robot.dynamics import apply_to_batch, hand_geom_ids
from copskin.robot.hand_data import JOINT_LIMITS, JOINT_NAMES
from copskin.sim.probe import pad_point

from . import shapes as S
from .grasp_ik import TIP_MODULE, finger_ik, pad_world
from .insertion_scene import InsertionSceneConfig, SceneIds, compile_scene, select_shapes

__all__ = ["Grasp", "WorstCase", "GRASP_FILE", "load_grasps", "save_grasps", "find_grasp", "verify_grasp",
           "restore_state", "peg_pose_from_palm"]

GRASP_FILE = Path(__file__).with_name("data") / "insertion_grasps.yaml"
_LO = np.array([JOINT_LIMITS[j][0] for j in JOINT_NAMES])
_HI = np.array([JOINT_LIMITS[j][1] for j in JOINT_NAMES])
#: a pose with the fingers curled and the thumb opposed, from which the search starts
SEED_POSE = np.array([0.0, 0.9, 0.7, 0.5] * 3 + [1.3, 0.6, 0.4, 0.6])
_TIPS = ("index_tip", "middle_tip", "ring_tip", "thumb_tip")


@dataclass
class WorstCase:
    """The randomization corner a grasp must survive: peg mass (kg), the sliding friction of
    the peg–hand contact, and the PD gain factors (paper Table 7 extremes)."""

    mass: float = 0.04
    friction: float = 0.2
    kp_scale: float = 0.8
    kv_scale: float = 0.7


@dataclass
class Grasp:
    """One stored grasp (see the module docstring). Angles in rad, lengths in m, frame ``B``
    the palm's. ``pivot`` is the point on the peg's axis (peg frame) at the pads' mean contact
    height: the reset tilts the peg about it. ``drift`` / ``tilt``: measured over the 2 s hold
    at the worst case; ``contacts``: the tip modules touching the peg at the end."""

    shape: str
    targets: list
    qpos: list
    peg_pos_b: list
    peg_quat_b: list
    pivot: list
    drift: float
    tilt: float
    contacts: list = field(default_factory=list)

    def arrays(self):
        return (np.asarray(self.targets, float), np.asarray(self.qpos, float), np.asarray(self.peg_pos_b, float),
                np.asarray(self.peg_quat_b, float), np.asarray(self.pivot, float))


def save_grasps(grasps: dict, scene: InsertionSceneConfig, worst: WorstCase, path=GRASP_FILE, meta=None) -> Path:
    """Write ``{shape: Grasp}`` as YAML (atomically), with the scene and worst case they hold in."""
    import dataclasses

    import yaml

    d = {"version": 1, "scene": scene.to_dict(), "worst_case": dataclasses.asdict(worst), "meta": meta or {},
         "grasps": {s: plain(g) for s, g in grasps.items()}}
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, yaml.safe_dump(d, sort_keys=False))
    return path


def load_grasps(path=GRASP_FILE) -> tuple[dict, InsertionSceneConfig]:
    """``({shape: Grasp}, scene config)`` from the stored YAML."""
    import yaml

    path = Path(path)
    if not path.exists():
        raise ValueError(f"load_grasps path: {path} does not exist; "
                         "run `python -m copskin.cli.tools.grasps` to search")
    d = yaml.safe_load(path.read_text())
    if d.get("version") != 1:
        raise ValueError(f"load_grasps path: {path} has version {d.get('version')}, expected 1")
    grasps = {s: Grasp(**g) for s, g in d["grasps"].items()}
    return grasps, InsertionSceneConfig.from_dict(d["scene"])


# ------------------------------------------------------------------------------------------
def _quat_mul(a, b) -> np.ndarray:
    """The Hamilton product of :func:`copskin.tasks.quat.quat_mul_t` on numpy quaternions (float64)."""
    import torch

    from .quat import quat_mul_t

    return quat_mul_t(torch.as_tensor(np.asarray(a, dtype=np.float64)),
                      torch.as_tensor(np.asarray(b, dtype=np.float64))).numpy()


def _mat(q):
    import mujoco

    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, np.asarray(q, float))
    return R.reshape(3, 3)


def peg_pose_from_palm(palm_pos, palm_quat, peg_pos_b, peg_quat_b):
    """World pose ``(pos, quat)`` of the peg from the palm's world pose and the peg's pose in ``B``."""
    R = _mat(palm_quat)
    return np.asarray(palm_pos) + R @ np.asarray(peg_pos_b), _quat_mul(palm_quat, peg_quat_b)


def _palm_pose(model, ids: SceneIds):
    return model.body_pos[ids.palm_body].copy(), model.body_quat[ids.palm_body].copy()


def restore_state(qpos_row: np.ndarray, model, ids: SceneIds, grasp: Grasp) -> None:
    """Write ``grasp``'s settled hand angles and peg pose (nominal palm pose) into one qpos row."""
    _, q, pos_b, quat_b, _ = grasp.arrays()
    pos, quat = peg_pose_from_palm(*_palm_pose(model, ids), pos_b, quat_b)
    qpos_row[ids.hand_qpos] = q
    qpos_row[ids.peg_qpos:ids.peg_qpos + 3] = pos
    qpos_row[ids.peg_qpos + 3:ids.peg_qpos + 7] = quat / np.linalg.norm(quat)


def _worst_batch(model, ids: SceneIds, shape: str, n: int, worst: WorstCase, nthread: int, away: bool = True):
    import mujoco.batch as mb

    b = mb.Batch(model, n, nthread)
    select_shapes(b, model, ids, [shape] * n, masses=worst.mass)
    fr = b.expand("geom_friction")
    fr[:, hand_geom_ids(model), 0] = worst.friction
    fr[:, ids.head_geoms[shape], 0] = min(worst.friction, 0.05)
    fr[:, model.geom("peg/handle").id, 0] = min(worst.friction, 0.05)
    kp = model.actuator_gainprm[ids.actuators, 0]
    kv = -model.actuator_biasprm[ids.actuators, 2]
    apply_to_batch(b, model, kp=kp * worst.kp_scale, kv=kv * worst.kv_scale)
    if away:  # hole and table out of reach: a dropped peg falls freely
        b.expand("body_pos")[:, ids.hole_body] = (1.0, 1.0, -1.0)
        tg = model.geom("table").id
        b.expand("geom_contype")[:, tg] = 0
        b.expand("geom_conaffinity")[:, tg] = 0
    return b


def _peg_in_palm(qpos, model, ids):
    """Peg position ``(n, 3)`` in the palm frame and the tilt of its axis from world z (rad)."""
    p_pos, p_quat = _palm_pose(model, ids)
    R = _mat(p_quat)
    pos = (qpos[:, ids.peg_qpos:ids.peg_qpos + 3] - p_pos) @ R
    quat = qpos[:, ids.peg_qpos + 3:ids.peg_qpos + 7]
    w, x, y, z = quat.T
    zz = 1 - 2 * (x * x + y * y)  # world z of the peg's z axis
    return pos, np.arccos(np.clip(zz / np.linalg.norm(quat, axis=1) ** 2, -1, 1))


def _candidates(model, ids, rng, n, centre=None, spread=1.0, max_tries=4000):
    """``n`` candidate dicts (module docstring, step 1–2); ``centre``: a previous candidate to
    sample around (local round), with ranges scaled by ``spread``."""
    import mujoco

    data = mujoco.MjData(model)
    r, gap = S.HANDLE_RADIUS, 1e-3
    out, tries = [], 0
    jacp, jacr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
    while len(out) < n and tries < max_tries:
        tries += 1
        c = centre or {}
        p = {}
        p["thumb_q"] = np.clip((c.get("thumb_q", SEED_POSE[12:]) + spread * rng.uniform(-0.3, 0.3, 4)),
                               _LO[12:], _HI[12:])
        p["uv"] = {f: (np.clip(c.get("uv", {}).get(f, (0.0, 0.3))[0] + spread * rng.uniform(-0.3, 0.3), -0.6, 0.6),
                       np.clip(c.get("uv", {}).get(f, (0.0, 0.3))[1] + spread * rng.uniform(-0.3, 0.3), -0.2, 0.8))
                   for f in ("index", "middle", "ring", "thumb")}
        p["alpha"] = np.clip(c.get("alpha", 0.6) + spread * rng.uniform(-0.35, 0.35), 0.2, 1.2)
        p["squeeze"] = np.clip(c.get("squeeze", 0.02) + spread * rng.uniform(-0.01, 0.01), 0.008, 0.035)
        p["height"] = np.clip(c.get("height", 0.055) + spread * rng.uniform(-0.01, 0.01), 0.04, 0.07)
        q = SEED_POSE.copy()
        q[12:] = p["thumb_q"]
        data.qpos[ids.hand_qpos] = q
        mujoco.mj_kinematics(model, data)
        p_s, n_s = pad_point("thumb_tip", *p["uv"]["thumb"])
        pt, nt = pad_world(model, data, "thumb_tip", p_s, n_s)
        nh = np.array([nt[0], nt[1], 0.0])
        if np.linalg.norm(nh) < 0.6:
            continue
        nh /= np.linalg.norm(nh)
        axis = pt - (r + gap) * nh
        away = -nh
        targets = {"thumb": (p_s, n_s, pt, nh)}
        for f, ang in (("index", p["alpha"]), ("middle", 0.0), ("ring", -p["alpha"])):
            ca, sa = math.cos(ang), math.sin(ang)
            d = np.array([ca * away[0] - sa * away[1], sa * away[0] + ca * away[1], 0.0])
            ps, ns = pad_point(TIP_MODULE[f], *p["uv"][f])
            targets[f] = (ps, ns, axis + (r + gap) * d, d)
        solved, err = finger_ik(model, data, ids.hand_qpos, ids.hand_dof, q,
                                {f: targets[f] for f in ("index", "middle", "ring")}, iters=30, normal_weight=0.005)
        touching = ["thumb"] + [f for f in ("index", "middle", "ring") if err[f][0] < 1.5e-3]
        if len(touching) < 3:
            continue
        q = solved.copy()
        for k, f in enumerate(("index", "middle", "ring")):
            if f not in touching:
                q[4 * k:4 * k + 4] = (0.0, 1.4, 1.3, 0.8)  # curled away, above the handle
        # first-order squeeze toward the axis
        tgt = q.copy()
        data.qpos[ids.hand_qpos] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        for f in touching:
            k = ("index", "middle", "ring", "thumb").index(f)
            ps, ns, _, d = targets[f]
            pw, _ = pad_world(model, data, TIP_MODULE[f], ps, ns)
            mujoco.mj_jac(model, data, jacp, jacr, pw, model.body(f"pad/{TIP_MODULE[f]}").id)
            J = jacp[:, ids.hand_dof[4 * k:4 * k + 4]]
            tgt[4 * k:4 * k + 4] += np.linalg.pinv(J) @ (-p["squeeze"] * d)
        tgt = np.clip(tgt, _LO, _HI)
        out.append(dict(par=p, q=q, targets=tgt, axis=axis, touching=touching))
    return out


def _simulate(model, ids, shape, cands, worst, nthread, closing=0.3, hold=2.0, settle=0.2):
    """Run candidates (module docstring step 3); returns the per-candidate arrays."""
    n = len(cands)
    b = _worst_batch(model, ids, shape, n, worst, nthread)
    qpos, ctrl = b.bind("qpos"), b.bind("ctrl")
    sd = b.bind("sensordata")
    grav = b.expand("opt.gravity")
    b.reset()
    p_pos, p_quat = _palm_pose(model, ids)
    for i, c in enumerate(cands):
        qpos[i, ids.hand_qpos] = c["q"]
        ctrl[i, ids.actuators] = c["targets"]
        qpos[i, ids.peg_qpos:ids.peg_qpos + 3] = c["axis"] - np.array([0.0, 0.0, c["par"]["height"]])
        qpos[i, ids.peg_qpos + 3:ids.peg_qpos + 7] = (1.0, 0.0, 0.0, 0.0)
    grav[:] = 0.0
    b.forward()
    dt = model.opt.timestep
    b.step(nstep=max(1, round(closing / dt)))
    grav[:] = model.opt.gravity
    b.step(nstep=max(1, round(settle / dt)))
    start, _ = _peg_in_palm(qpos, model, ids)
    b.step(nstep=max(1, round(hold / dt)))
    end, tilt = _peg_in_palm(qpos, model, ids)
    adr = {m: model.sensor_adr[model.sensor(f"contact/{m}").id] for m in _TIPS}
    touching = np.stack([sd[:, adr[m]] > 0 for m in _TIPS], axis=1)
    return dict(drift=np.linalg.norm(end - start, axis=1), tilt=tilt, qpos=qpos.copy(), ctrl=ctrl.copy(),
                touching=touching, end=end)


def _score(res, model, ids, cfg: InsertionSceneConfig, start_gap: float):
    """Lower is better: drift (mm) + 20·tilt (rad) + 0.2·|height error| (mm); inf if < 3 pads."""
    z_nominal = cfg.hole_floor + S.HOLE_DEPTH + start_gap
    palm = np.asarray(cfg.palm_pos, float)
    z = palm[2] + (_mat(_palm_pose(model, ids)[1]) @ res["end"].T)[2]
    s = 1e3 * res["drift"] + 20 * res["tilt"] + 0.2 * 1e3 * np.abs(z - z_nominal)
    s[res["touching"].sum(1) < 3] = np.inf
    s[~np.isfinite(s)] = np.inf
    return s


def find_grasp(shape: str, cfg: InsertionSceneConfig | None = None, worst: WorstCase | None = None,
               n: int = 64, rounds: int = 2, seed: int = 0, nthread: int = 2, start_gap: float = 0.008,
               log=print) -> Grasp:
    """Search a grasp for ``shape`` (module docstring). ``start_gap``: the wanted height (m) of
    the head's bottom above the hole's rim. Raises ``RuntimeError`` if nothing holds."""
    cfg = cfg or InsertionSceneConfig()
    worst = worst or WorstCase()
    S.check_shape(shape)
    model, ids = compile_scene(cfg)
    rng = np.random.default_rng(seed)
    best, best_score, best_res = None, np.inf, None
    for rnd in range(rounds):
        t0 = time.time()
        cands = _candidates(model, ids, rng, n, centre=None if best is None else best["par"],
                            spread=1.0 if best is None else 0.35)
        if not cands:
            break
        res = _simulate(model, ids, shape, cands, worst, nthread)
        score = _score(res, model, ids, cfg, start_gap)
        i = int(np.argmin(score))
        log(f"{shape}: round {rnd}: {len(cands)} candidates ({int(np.isfinite(score).sum())} held by >= 3 pads), "
            f"best score {score[i]:.2f} (drift {1e3 * res['drift'][i]:.2f} mm, tilt {res['tilt'][i]:.3f} rad, "
            f"pads {int(res['touching'][i].sum())}), {time.time() - t0:.1f} s")
        if score[i] < best_score:
            best, best_score = cands[i], float(score[i])
            best_res = {k: v[i] for k, v in res.items()}
    if best is None or not np.isfinite(best_score):
        raise RuntimeError(f"find_grasp: no candidate held the {shape} peg")
    qrow = best_res["qpos"]
    p_pos, p_quat = _palm_pose(model, ids)
    R = _mat(p_quat)
    pos_b = R.T @ (qrow[ids.peg_qpos:ids.peg_qpos + 3] - p_pos)
    quat_w = qrow[ids.peg_qpos + 3:ids.peg_qpos + 7]
    quat_b = _quat_mul(p_quat * np.array([1, -1, -1, -1]), quat_w)
    pivot = np.array([0.0, 0.0, best["par"]["height"]])
    return Grasp(shape=shape, targets=best_res["ctrl"][ids.actuators].tolist(),
                 qpos=qrow[ids.hand_qpos].tolist(), peg_pos_b=pos_b.tolist(),
                 peg_quat_b=(quat_b / np.linalg.norm(quat_b)).tolist(), pivot=pivot.tolist(),
                 drift=float(best_res["drift"]), tilt=float(best_res["tilt"]),
                 contacts=[m for m, t in zip(_TIPS, best_res["touching"]) if t])


def verify_grasp(grasp: Grasp, cfg: InsertionSceneConfig | None = None, worst: WorstCase | None = None,
                 duration: float = 2.0, yaws: Sequence[float] = (0.0,), nthread: int = 1) -> np.ndarray:
    """Replay ``grasp`` from its stored state (one simulation per yaw of the peg about its own
    axis), hold ``duration`` s with gravity at ``worst``; returns the peg's displacement
    relative to the palm (m) per yaw. The hand starts at the stored angles and targets, the
    peg at its stored pose: nothing holds it but the pads."""
    cfg = cfg or InsertionSceneConfig()
    worst = worst or WorstCase()
    model, ids = compile_scene(cfg)
    n = len(yaws)
    b = _worst_batch(model, ids, grasp.shape, n, worst, nthread)
    qpos, ctrl = b.bind("qpos"), b.bind("ctrl")
    b.reset()
    targets = grasp.arrays()[0]
    for i, yaw in enumerate(yaws):
        restore_state(qpos[i], model, ids, grasp)
        qz = np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])
        q = qpos[i, ids.peg_qpos + 3:ids.peg_qpos + 7].copy()
        qpos[i, ids.peg_qpos + 3:ids.peg_qpos + 7] = _quat_mul(q, qz)  # about the peg's own z
        ctrl[i, ids.actuators] = targets
    b.forward()
    start, _ = _peg_in_palm(qpos, model, ids)
    b.step(nstep=max(1, round(duration / model.opt.timestep)))
    end, _ = _peg_in_palm(qpos, model, ids)
    return np.linalg.norm(end - start, axis=1)
