"""Calibration data collected in simulation (``copskin calibrate collect``).

Scene: the hand with gravity on, a stiff PD (``kp = 200`` N·m/rad, no joint friction by
default) holding a nominal pose, plus a probe sphere on three world-axis slide joints driven by
three force motors (gravity-compensated). One ``mujoco.batch`` simulation per sample:

* contact samples: a random point of the module's taxel area (``SensorArray.sample_surface``)
  and a force ``F (n + s t)`` with ``n`` the pad's inward normal there, ``t`` a random unit
  tangent, ``s ~ U(0, shear)`` and ``F ~ U(force_min, force_max)``; the probe starts
  ``radius + gap`` outside the point and is pushed with that constant force until it rests;
* idle samples (``idle_fraction``): the probe parked away, no force — the torque at the same
  pose without contact that the fit tares with.

Once the probes rest (``duration``), each sample records the finger's ``q``, the actuators'
torques (``actuator_force``, gravity included) plus Gaussian noise ``tau_noise``, and taxel
readings made from MuJoCo's own contact (the module's netforce sensor: full force on the pad
and point, in ``S``) by ``response``: ``"cop"`` — the CoP mapping ``cop_to_taxels`` (σ =
``sigma_per_pitch``), as the paper's simulation makes taxel-level observations — or
``"elastic"`` — the independent elastic-layer response (:mod:`.response`, ``layer``); then
rotated into hidden "true" taxel frames ``R_i = ΔR_i R_i,nominal`` (``ΔR_i`` about random axes
by ``U(0, max_offset_deg)``) plus Gaussian noise ``taxel_noise`` per axis. Samples whose probe
touched anything but the module, or had not come to rest, are rejected and replaced.

The default pose is the finger's (:func:`default_pose`: ``(0, 0.3, 0.3, 0.3)`` for the fingers,
``(0.6, 0.3, 0.3, 0.3)`` for the thumb, whose joint 0 starts at 0.263 rad); a pose outside the
joint ranges is an error (:func:`check_pose_limits`).

Several calibration poses (``poses``, default the one ``pose``): the samples are split evenly
over them, each pose with its own idle frames (so the fit tares each pose separately), and the
frames are interleaved; the hidden rotations are the same for all. At one pose the torques pin
a common rotation of all taxels in the flexion plane worst (the flexion torques are nearly
collinear there); other bends change the lever arms.

Samples are independent quasi-static presses; ``time`` is ``index / rate`` (20 Hz, as the
paper's 2400 samples in 2 min).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np
import torch

from copskin.robot.allegro import HandConfig, build, compile_model
from copskin.robot.dynamics import HandDynamics
from copskin.robot.hand_data import JOINT_LIMITS, JOINT_NAMES, MODULE_PLACEMENTS
from copskin.robot.pads import pad_normals
from copskin.tactile.cop import DEFAULT_SIGMA_PER_PITCH, cop_to_taxels, sensor_to_taxel
from copskin.tactile.rotations import random_rotation
from copskin.tactile.xela import allegro_right

from .dataset import CalibrationRecording, finger_joints, finger_of_module
from .response import ElasticLayer, elastic_taxel_forces

__all__ = ["CollectConfig", "CollectResult", "collect", "collect_spec", "RESPONSES", "MULTI_POSES",
           "THUMB_MULTI_POSES", "DEFAULT_POSES", "default_pose", "multi_poses", "check_pose_limits"]

#: three calibration poses of a finger (abduction, three flexions; rad): the paper's kind of
#: nominal bend, a deeper bend, and a spread, distal-heavy one (``--multi-pose``)
MULTI_POSES = ((0.0, 0.3, 0.3, 0.3), (0.0, 0.8, 0.6, 0.4), (0.2, 0.1, 1.0, 0.6))

#: the same for the thumb, whose joint 0 (the opposition rotation) ranges over [0.263, 1.396]
#: rad: the finger poses' 0 and 0.2 lie outside it (issue 18), so joint 0 is 0.6 (the probe
#: scene's ``HOLD_POSE``, mid-range) and 1.0 for the third pose; flexions as for the fingers
THUMB_MULTI_POSES = ((0.6, 0.3, 0.3, 0.3), (0.6, 0.8, 0.6, 0.4), (1.0, 0.1, 1.0, 0.6))

#: the default calibration pose per finger (rad): the first of its multi poses. The thumb's used
#: to be the fingers' (0, 0.3, 0.3, 0.3): its joint 0 then sat at its 0.263 rad limit, the pad
#: 0.263 rad from where collect aimed the probes (planned at the commanded pose), and 12 643
#: presses on real.yaml's thumb were rejected (2/3 of the probes missed the pad)
DEFAULT_POSES = {"index": MULTI_POSES[0], "middle": MULTI_POSES[0], "ring": MULTI_POSES[0],
                 "thumb": THUMB_MULTI_POSES[0]}


def default_pose(module: str) -> tuple:
    """The default calibration pose of ``module``'s finger (:data:`DEFAULT_POSES`)."""
    return DEFAULT_POSES[finger_of_module(module)]


def multi_poses(module: str) -> tuple:
    """The three built-in calibration poses of ``module``'s finger (``--multi-pose``)."""
    return THUMB_MULTI_POSES if finger_of_module(module) == "thumb" else MULTI_POSES

#: how readings are made from MuJoCo's contact: the CoP mapping (the paper's simulation
#: pipeline) or the independent elastic-layer response
RESPONSES = ("cop", "elastic")


@dataclass
class CollectConfig:
    """Options of :func:`collect` (SI units; angles in degrees where named so)."""

    module: str = "index_tip"
    samples: int = 2400
    idle_fraction: float = 0.1
    force_min: float = 0.3
    force_max: float = 2.0
    shear: float = 0.5
    max_offset_deg: float = 30.0
    tau_noise: float = 0.002
    taxel_noise: float = 0.005
    pose: tuple | None = None  # None: the finger's default_pose(module)
    poses: tuple | None = None
    kp: float = 200.0
    kv: float = 2.0
    frictionloss: float = 0.0
    probe_radius: float = 0.004
    probe_mass: float = 0.02
    probe_damping: float = 2.0
    gap: float = 0.0003
    duration: float = 0.4
    timestep: float = 0.002
    rate: float = 20.0
    seed: int = 0
    nthread: int = 2
    response: str = "elastic"
    sigma_per_pitch: float = DEFAULT_SIGMA_PER_PITCH
    layer: ElasticLayer = field(default_factory=ElasticLayer)

    def validate(self) -> None:
        finger_of_module(self.module)
        if int(self.samples) < 1:
            raise ValueError(f"CollectConfig samples: expected >= 1, got {self.samples}")
        if not 0 <= self.idle_fraction < 1:
            raise ValueError(f"CollectConfig idle_fraction: expected in [0, 1), got {self.idle_fraction}")
        if not 0 < self.force_min <= self.force_max:
            raise ValueError(f"CollectConfig force_min/max: expected 0 < min <= max N, got {self.force_min}, {self.force_max}")
        if not 0 <= self.shear < 1:
            raise ValueError(f"CollectConfig shear: expected a shear/normal ratio in [0, 1) (inside the pads' "
                             f"friction cone, μ = 1), got {self.shear}")
        if not 0 <= self.max_offset_deg <= 180:
            raise ValueError(f"CollectConfig max_offset_deg: expected in [0, 180], got {self.max_offset_deg}")
        if self.tau_noise < 0 or self.taxel_noise < 0:
            raise ValueError("CollectConfig tau_noise, taxel_noise: expected >= 0")
        for k, pose in enumerate(self.pose_list()):
            name = "pose" if self.poses is None else f"poses[{k}]"
            if len(tuple(pose)) != 4 or not all(math.isfinite(float(v)) and abs(float(v)) < 2.0 for v in pose):
                raise ValueError(f"CollectConfig {name}: expected 4 finite joint angles (rad, |q| < 2), got {pose}")
            check_pose_limits(self.module, pose, f"CollectConfig {name}")
        if self.poses is not None and not 1 <= len(self.poses) <= int(self.samples):
            raise ValueError(f"CollectConfig poses: expected 1 to samples ({self.samples}) poses, got {len(self.poses)}")
        per_pose = int(self.samples) // len(self.pose_list())
        if self.idle_fraction > 0 and per_pose - int(round(per_pose * (1 - self.idle_fraction))) < 1:
            raise ValueError(f"CollectConfig samples: {self.samples} samples over {len(self.pose_list())} poses leave "
                             f"a pose without idle frames to tare it (idle_fraction {self.idle_fraction}); collect more")
        if self.response not in RESPONSES:
            raise ValueError(f"CollectConfig response: expected one of {RESPONSES}, got {self.response!r}")
        if not self.sigma_per_pitch > 0:
            raise ValueError(f"CollectConfig sigma_per_pitch: expected > 0, got {self.sigma_per_pitch}")
        self.layer.validate()

    def pose_list(self) -> list:
        """The calibration poses: ``poses``, or ``[pose]``."""
        if self.poses is not None:
            return [tuple(p) for p in self.poses]
        return [tuple(self.pose) if self.pose is not None else default_pose(self.module)]

    def to_dict(self) -> dict:
        d = asdict(self)
        d["pose"] = [float(x) for x in (self.pose if self.pose is not None else default_pose(self.module))]
        if self.poses is not None:
            d["poses"] = [[float(x) for x in p] for p in self.poses]
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "CollectConfig":
        d = dict(d)
        if isinstance(d.get("layer"), dict):
            d["layer"] = ElasticLayer(**d["layer"])
        if "pose" in d:
            d["pose"] = tuple(d["pose"])
        if d.get("poses") is not None:
            d["poses"] = tuple(tuple(p) for p in d["poses"])
        return cls(**d)


def check_pose_limits(module: str, pose, what: str = "pose") -> None:
    """A calibration pose must lie inside the finger's joint ranges (``JOINT_LIMITS``), else an
    error naming ``what`` and the joint: the hold would press the joint against its limit, where
    the limit constraint, not the actuator, carries part of each press's torque, and the pad would
    not be where collect plans the presses (they are aimed at the commanded pose)."""
    for j, v in zip(finger_joints(finger_of_module(module)), pose):
        lo, hi = JOINT_LIMITS[j]
        if not lo <= float(v) <= hi:
            raise ValueError(f"{what}: {j} = {float(v):g} rad is outside its range [{lo:g}, {hi:g}] rad (the hold "
                             f"would rest the joint on its limit, which then carries the presses' torque and puts "
                             f"the pad elsewhere than the probes are aimed); default for {module}: "
                             f"{','.join(f'{x:g}' for x in default_pose(module))}")


@dataclass
class CollectResult:
    """The recording, the hidden true rotations ``(N, 3, 3)``, the ground-truth contacts
    (``force_s``, ``point_s`` per recording row, zero on idle rows), counts, and the torques
    before the noise was added (``tau_clean (T, 4)``, for evaluation)."""

    recording: CalibrationRecording
    true_rotations: np.ndarray
    force_s: np.ndarray
    point_s: np.ndarray
    rejected: int
    config: CollectConfig
    tau_clean: np.ndarray | None = None


def collect_spec(cfg: CollectConfig):
    """The hand (gravity on, stiff hold) plus the three-axis force probe, as an ``MjSpec``."""
    import mujoco

    dyn = HandDynamics(kp=cfg.kp, kv=cfg.kv, torque_limit=5.0, frictionloss=cfg.frictionloss)
    spec = build(HandConfig(dynamics=dyn, timestep=cfg.timestep, modules=[cfg.module]), taxel_sites=False)
    body = spec.worldbody.add_body(name="probe", pos=[0.3, 0.0, 0.0])
    body.gravcomp = 1.0
    for ax, name in ((0, "x"), (1, "y"), (2, "z")):
        axis = [0.0, 0.0, 0.0]
        axis[ax] = 1.0
        body.add_joint(name=f"probe/{name}", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=axis, damping=cfg.probe_damping)
        spec.add_actuator(name=f"probe/f{name}", target=f"probe/{name}", trntype=mujoco.mjtTrn.mjTRN_JOINT,
                          gaintype=mujoco.mjtGain.mjGAIN_FIXED, gainprm=[1.0] + [0.0] * 9,
                          ctrllimited=mujoco.mjtLimited.mjLIMITED_TRUE, ctrlrange=[-20.0, 20.0])
    body.add_geom(name="probe/tip", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[cfg.probe_radius, 0, 0],
                  mass=cfg.probe_mass)
    s = spec.add_sensor(name="contact/probe_hand", type=mujoco.mjtSensor.mjSENS_CONTACT,
                        objtype=mujoco.mjtObj.mjOBJ_BODY, objname="probe",
                        reftype=mujoco.mjtObj.mjOBJ_XBODY, refname="palm")
    s.intprm = [1 | 2, 3, 1]  # found | force, netforce
    return spec


def _plan(cfg: CollectConfig, array, n: int, g: torch.Generator):
    """Target points ``(n, 3)``, inward normals ``(n, 3)`` and forces ``(n, 3)`` in ``S``."""
    p = array.sample_surface(n, g).numpy()
    nrm = pad_normals(MODULE_PLACEMENTS[cfg.module].kind, p)
    t = torch.randn(n, 3, generator=g, dtype=torch.float64).numpy()
    t -= nrm * np.einsum("ij,ij->i", t, nrm)[:, None]
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    s = cfg.shear * torch.rand(n, generator=g, dtype=torch.float64).numpy()
    mag = cfg.force_min + (cfg.force_max - cfg.force_min) * torch.rand(n, generator=g, dtype=torch.float64).numpy()
    d = nrm + s[:, None] * t
    return p, nrm, mag[:, None] * d / np.linalg.norm(d, axis=1, keepdims=True)


def _simulate(cfg, model, pose, p_w, n_w, f_w, active):
    """Run one simulation per row; returns (q (n, 4), tau (n, 4), sensordata, probe speed)."""
    import mujoco
    import mujoco.batch

    n = len(p_w)
    batch = mujoco.batch.Batch(model, n, int(cfg.nthread))
    pid = model.body("probe").id
    start = np.where(active[:, None], p_w - (cfg.probe_radius + cfg.gap) * n_w, p_w - 0.05 * n_w)
    batch.expand("body_pos")[:, pid] = start
    qpos, ctrl, qvel = batch.bind("qpos"), batch.bind("ctrl"), batch.bind("qvel")
    sd, af = batch.bind("sensordata"), batch.bind("actuator_force")
    batch.reset()
    adr = [model.jnt_qposadr[model.joint(j).id] for j in JOINT_NAMES]
    act = [model.actuator(j).id for j in JOINT_NAMES]
    q_all = np.zeros(16)
    fj = finger_joints(finger_of_module(cfg.module))
    for j, v in zip(fj, pose):
        q_all[JOINT_NAMES.index(j)] = v
    qpos[:, adr] = q_all
    ctrl[:, act] = q_all
    for k, name in enumerate("xyz"):
        ctrl[:, model.actuator(f"probe/f{name}").id] = np.where(active, f_w[:, k], 0.0)
    batch.forward()
    batch.step(nstep=max(1, int(round(cfg.duration / model.opt.timestep))), stage=mujoco.mjtStage.mjSTAGE_ACC)
    fin = [JOINT_NAMES.index(j) for j in fj]
    padr = [model.jnt_dofadr[model.joint(f"probe/{a}").id] for a in "xyz"]
    return (np.array(qpos)[:, [adr[i] for i in fin]].copy(), np.array(af)[:, [act[i] for i in fin]].copy(),
            np.array(sd).copy(), np.linalg.norm(np.array(qvel)[:, padr], axis=1))


def _collect_pose(cfg: CollectConfig, model, array, pose, samples: int, g: torch.Generator, tick):
    """``samples`` presses (with the idle fraction) at one ``pose``: lists of ``q``, ``tau``,
    force ``f`` and point ``p`` (in ``S``) arrays, and the number rejected."""
    import mujoco

    data = mujoco.MjData(model)
    fj = finger_joints(finger_of_module(cfg.module))
    for j, v in zip(fj, pose):
        data.qpos[model.jnt_qposadr[model.joint(j).id]] = v
    mujoco.mj_kinematics(model, data)
    site = model.site(f"module/{cfg.module}").id
    R_ws, o_ws = data.site_xmat[site].reshape(3, 3).copy(), data.site_xpos[site].copy()
    sadr = model.sensor_adr[model.sensor(f"contact/{cfg.module}").id]
    padr = model.sensor_adr[model.sensor("contact/probe_hand").id]

    n_contact = int(round(samples * (1 - cfg.idle_fraction)))
    n_idle = int(samples) - n_contact
    kept = dict(q=[], tau=[], f=[], p=[])
    rejected = 0
    need = n_contact
    first = True
    while need > 0 or first:
        m = int(math.ceil(need * 1.15)) + 4 if need > 0 else 0
        p_s, n_s, f_s = _plan(cfg, array, max(m, 1), g)
        rows_active = np.ones(len(p_s), bool)
        if first:  # idle samples ride along in the first batch
            p_s = np.concatenate([p_s, np.tile(array.positions_np.mean(0), (n_idle, 1))])
            n_s = np.concatenate([n_s, np.tile([0.0, 0.0, -1.0], (n_idle, 1))])
            f_s = np.concatenate([f_s, np.zeros((n_idle, 3))])
            rows_active = np.concatenate([rows_active, np.zeros(n_idle, bool)])
        q, tau, sd, speed = _simulate(cfg, model, pose, o_ws + p_s @ R_ws.T, n_s @ R_ws.T, f_s @ R_ws.T, rows_active)
        found, f_w, pt_w = sd[:, sadr], sd[:, sadr + 1:sadr + 4], sd[:, sadr + 4:sadr + 7]
        f_all = sd[:, padr + 1:padr + 4]
        ok_contact = rows_active & (found > 0) & (np.linalg.norm(f_all - f_w, axis=1) < 1e-4 * np.maximum(1, np.linalg.norm(f_all, axis=1))) \
            & (speed < 1e-3)
        ok_idle = (~rows_active) & (sd[:, padr] == 0)
        rejected += int((rows_active & ~ok_contact).sum())
        take = np.nonzero(ok_contact)[0][:max(need, 0)]
        idle_rows = np.nonzero(ok_idle)[0] if first else np.zeros(0, int)
        if first and len(idle_rows) != n_idle:
            raise RuntimeError(f"collect: {n_idle - len(idle_rows)} idle probes touched the hand")
        for rows, is_contact in ((take, True), (idle_rows, False)):
            kept["q"].append(q[rows])
            kept["tau"].append(tau[rows])
            kept["f"].append(f_w[rows] @ R_ws if is_contact else np.zeros((len(rows), 3)))
            kept["p"].append((pt_w[rows] - o_ws) @ R_ws if is_contact else np.zeros((len(rows), 3)))
        need -= len(take)
        first = False
        tick(len(take))
        if rejected > 5 * samples + 100:
            raise RuntimeError(f"collect: {rejected} presses rejected (probe touching other parts or not at "
                               f"rest); check the pose and the probe settings")
    return kept, rejected


def collect(cfg: CollectConfig | None = None, progress=None) -> CollectResult:
    """Collect a calibration recording in simulation (see the module docstring)."""
    cfg = cfg or CollectConfig()
    cfg.validate()
    g = torch.Generator().manual_seed(int(cfg.seed))
    rng = np.random.default_rng(int(cfg.seed))
    array = allegro_right()[cfg.module]
    kind = MODULE_PLACEMENTS[cfg.module].kind
    model = compile_model(collect_spec(cfg))
    poses = cfg.pose_list()
    n_pose = np.full(len(poses), int(cfg.samples) // len(poses))
    n_pose[: int(cfg.samples) % len(poses)] += 1
    kept = dict(q=[], tau=[], f=[], p=[])
    rejected = 0
    done = [0]
    n_contact_all = sum(int(round(n * (1 - cfg.idle_fraction))) for n in n_pose)

    def tick(k):
        done[0] += k
        if progress is not None:
            progress(done[0], n_contact_all)

    for pose, n in zip(poses, n_pose):
        part, rej = _collect_pose(cfg, model, array, pose, int(n), g, tick)
        rejected += rej
        for key in kept:
            kept[key].extend(part[key])
    q = np.concatenate(kept["q"])
    tau = np.concatenate(kept["tau"])
    force_s = np.concatenate(kept["f"])
    point_s = np.concatenate(kept["p"])
    order = rng.permutation(len(q))  # interleave idle and contact frames like a real session
    q, tau, force_s, point_s = q[order], tau[order], force_s[order], point_s[order]
    contact = np.linalg.norm(force_s, axis=1) > 0
    f_sensor = np.zeros((len(q), array.num_taxels, 3))
    normal = pad_normals(kind, point_s)
    if contact.any() and cfg.response == "cop":  # the paper's pipeline: cop_to_taxels of the simulated CoP

        f_sensor[contact] = cop_to_taxels(torch.from_numpy(force_s[contact]), torch.from_numpy(point_s[contact]),
                                          array.positions, array.normals, cfg.sigma_per_pitch * array.pitch,
                                          array.pitch).numpy()
    elif contact.any():
        f_sensor[contact] = elastic_taxel_forces(torch.from_numpy(force_s[contact]), torch.from_numpy(point_s[contact]),
                                                 torch.from_numpy(normal[contact]), array, cfg.layer).numpy()
    true_rot = (random_rotation((array.num_taxels,), math.radians(cfg.max_offset_deg), g) @ array.rotations).numpy()
    readings = sensor_to_taxel(torch.from_numpy(f_sensor), torch.from_numpy(true_rot)).numpy()
    readings = readings + cfg.taxel_noise * rng.standard_normal(readings.shape)
    tau_clean = tau.copy()
    tau = tau + cfg.tau_noise * rng.standard_normal(tau.shape)
    rec = CalibrationRecording(q=q, tau=tau, taxel_forces=readings, time=np.arange(len(q)) / cfg.rate,
                               module=cfg.module, finger=finger_of_module(cfg.module),
                               attrs={"source": "copskin calibrate collect (simulation)"}).validate()
    return CollectResult(rec, true_rot, force_s, point_s, rejected, cfg, tau_clean)
