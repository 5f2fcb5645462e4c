"""Ball balancing (paper §4, App. D–F): keep a ball centred on a plate held by four fingertips.

Scene (:mod:`.balance_scene`): the palm-up hand, a square plate (12 cm, ~50 g) resting level
on the four fingertips in a solved support pose, a ball on the plate. Blind: the actor sees
joint angles, its previous action and touch of the four fingertips. Control 20 Hz (10 ms × 5),
PD gains P 6.0 / D 0.15, action scale 0.05.

Physics for speed (``docs/benchmarks.md``, balance physics): the 368 taxel sites are left out
of the model (``taxel_sites=False``: the CoP pipeline reads the module frames only), only the
four supporting fingertips collide (``collide="tips"``: link_3 boxes, tip pads, shields), and
the step is 10 ms × 5 substeps (was 5 ms × 10). The privileged controller's table is unchanged
within its spread (32 trials per ball: overall 17.25 ± 5.59 s new, 17.21 ± 5.62 s old; the
training ball 7.90 ± 3.40 s new, 7.80 ± 3.48 s old); ``timestep=0.005, substeps=10,
taxel_sites=True, collide="all"`` restores the previous scene.

Rewards (paper Table 6; ``r = dt · Σ w_k · term_k`` per control step, weights as printed,
penalties subtracted, every term scaled by the control period dt = 0.05 s as IsaacLab's reward
manager does — ``reward_dt=True`` is this task's default: unscaled, the −200 fall penalty put the
critic's targets in the hundreds and its loss near 1.6e4 through the first 60 iterations):

=====================  ==========================================================  =======
term                   value                                                       weight
=====================  ==========================================================  =======
goal_distance          exp(−‖d_goal‖ / 0.05), d_goal = ball − plate centre,        +1.0
                       in the plate's plane (the height of the ball above the
                       plate centre is constant and not a distance to the goal)
plate_contact          Σ_i 1(‖f_i‖ > 0) over the observed modules (the table       +0.2
                       prints ≥ 0, always true; the intent is "sensor in contact")
ball_plate_velocity    tanh(‖v_ball − v_plate‖ / 0.3)                              −1.0
plate_position         tanh(‖p_plate − p_plate,default‖ / 0.15)                    −1.0
plate_yaw              tanh(|yaw of the plate w.r.t. its default| / 0.5)           −1.0
ball_fallen            1(ball fallen)                                              −200.0
action_diff            tanh(‖a_t − a_{t−1}‖² / 16)                                 −1.0
=====================  ==========================================================  =======

The table is data: ``cfg.rewards`` (:class:`BalanceRewards`, one row per term: signed weight
and the kernel scale — the 0.05, 0.3, 0.15, 0.5 and 16 above; 0 N is plate_contact's threshold),
saved in the run's ``task.yaml`` and overridden like any field (``--set
rewards.goal_distance.weight=2``, ``--set rewards.plate_yaw.scale=0.25``); the terms are the
small functions at the end of this module (:data:`REWARD_FUNCTIONS`).

"Ball fallen" (termination): the ball's centre is more than its radius below the plate's
default top surface (the paper's absolute 0.2 m threshold belongs to its scene's height).

Randomization (paper Table 7, per episode; the table is ``cfg.randomization``,
:class:`BalanceRandomization`, e.g. ``--set ball_mass=[0.1,0.1]``): ball mass U(0.05, 0.25) kg; ball and plate
friction — MuJoCo has one sliding coefficient per geom pair (the larger of the two geoms'),
so of the table's static and dynamic ranges the dynamic one is sampled and used: ball and
plate U(0.0, 0.01), hand U(1.8, 1.9); ball initial position: the table's U(−5, 5) cm per axis
scaled (``ball_offset_scale`` 0.3 → ±1.5 cm): the ball — up to 5× the plate's mass —
must start inside the fingertips' support triangle (inscribed radius ≈ 2.4 cm about the plate centre), or the plate tips over at once; plate mass U(0.035, 0.055) kg (inertia scaled with it); plate position
U(−0.5, 0.5) cm per horizontal axis; hand roll and pitch U(−0.02, 0.02) rad (+ ``hand_tilt_bias``,
(0, 0) by default: a consistent tilt for easy variants); hand joint
angles U(−0.05, 0.05) rad — a perturbation of the initial joint *state*: the PD targets start at
the nominal support pose, so the servos pull the fingers back within the first ~0.1 s
(``joint_offset_targets=True`` makes the targets carry the offsets too: the offset pose is then
held and the plate rests tilted by up to ~5° unless the policy undoes offsets that its ±0.1 rad
joint-angle noise hides from it); PD gains, observation noise and delays in the shared pipeline.
At reset the plate is placed level 0.2 mm above the highest fingertip (after the joint
offsets and the hand tilt) and the ball at rest on it; the plate settles onto the tips in the
first control step (a drop of at most a few mm). ``reset_settle_s > 0`` would let the plate
settle first (the ball waits on the floor and is placed on the settled plate), at the price
of that much physics per reset.

Evaluation balls (``ball="tennis" | "baseball" | "moon" | "field_hockey"``) keep their real
mass and friction (not randomized) and run with the evaluation cap ``eval_cap_s`` (20 s);
``episode_metrics`` reports ``time_to_fall_s`` (episode length of the episodes that ended,
the cap for those that did not fall) and ``fell`` (fraction).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import torch

from copskin.robot.dynamics import hand_geom_ids

from .actions import ActionConfig
from .balance_scene import (BALLS, BASE_Z, SUPPORT_PITCH, SUPPORT_Q, TIP_FINGERS, build_balance_spec, hand_quat,
                            limit_collisions_to_tips, support_check)
from .base import Task
from .config import Randomization, RewardTermCfg, TaskConfig, reward_term
from .quat import quat_mul_t, quat_rotate_t

__all__ = ["BalanceConfig", "BalanceRewards", "BalanceRandomization", "BalanceTask", "REWARD_FUNCTIONS", "COLLIDE"]

#: which hand geoms collide (``BalanceConfig.collide``): ``"all"`` every link and pad;
#: ``"tips"`` only the distal links of the four supporting fingers (link box, tip pads, shield):
#: nothing else on the palm-up hand can reach the plate or the ball before the episode ends
COLLIDE = ("all", "tips")

@dataclass
class BalanceRewards:
    """Table 6, ball balancing: ``weight`` signed (penalties negative), ``scale`` the kernel
    scale of the term's function (:data:`REWARD_FUNCTIONS`, module docstring)."""

    goal_distance: RewardTermCfg = reward_term(1.0, 0.05)          # exp(−d / scale), m
    plate_contact: RewardTermCfg = reward_term(0.2, 0.0)           # Σ 1(‖f_i‖ > scale), N
    ball_plate_velocity: RewardTermCfg = reward_term(-1.0, 0.3)    # tanh(‖v_b − v_p‖ / scale), m/s
    plate_position: RewardTermCfg = reward_term(-1.0, 0.15)        # tanh(‖p − p_default‖ / scale), m
    plate_yaw: RewardTermCfg = reward_term(-1.0, 0.5)              # tanh(|yaw| / scale), rad
    ball_fallen: RewardTermCfg = reward_term(-200.0)               # 1(ball fallen)
    action_diff: RewardTermCfg = reward_term(-1.0, 16.0)           # tanh(‖a_t − a_{t−1}‖² / scale)


@dataclass
class BalanceRandomization(Randomization):
    """Table 7, ball balancing (module docstring), per episode. Pairs ``(lo, hi)``: ``U(lo, hi)``;
    numbers ``a``: offsets ``+U(−a, a)``. Frictions are the dynamic ranges (MuJoCo has one
    sliding coefficient: the table's static ranges, ball and plate [0.01, 0.02], hand
    [1.9, 2.0], are not sampled). ``ball_offset`` is the table's ±5 cm, drawn scaled by
    ``ball_offset_scale`` (not a Table 7 row: the ball must start inside the support triangle)."""

    ball_mass: tuple[float, float] = (0.05, 0.25)       # kg
    ball_friction: tuple[float, float] = (0.0, 0.01)
    ball_offset: float = 0.05                           # m, per plate axis
    ball_offset_scale: float = 0.3
    plate_mass: tuple[float, float] = (0.035, 0.055)    # kg (inertia scaled with it)
    plate_friction: tuple[float, float] = (0.0, 0.01)
    plate_offset: float = 0.005                         # m, per horizontal axis
    hand_friction: tuple[float, float] = (1.8, 1.9)
    hand_tilt: float = 0.02                             # rad, roll and pitch of the base
    joint_offset: float = 0.05                          # rad, on the initial joint state

    def validate(self, owner: str = "BalanceConfig") -> None:
        super().validate(owner)
        for k in ("plate_mass", "plate_friction", "ball_mass", "ball_friction", "hand_friction"):
            lo, hi = getattr(self, k)
            if not 0 <= lo <= hi:
                raise ValueError(f"{owner} randomization.{k}: expected 0 <= lo <= hi, got {(lo, hi)}")
        if self.plate_mass[0] <= 0 or self.ball_mass[0] <= 0:
            raise ValueError(f"{owner} randomization.plate_mass/ball_mass: expected positive masses")
        for k in ("ball_offset", "ball_offset_scale", "plate_offset", "hand_tilt", "joint_offset"):
            if not getattr(self, k) >= 0:
                raise ValueError(f"{owner} randomization.{k}: expected a half-range >= 0, got {getattr(self, k)}")


@dataclass
class BalanceConfig(TaskConfig):
    """Ball balancing settings (module docstring); ``rewards`` and ``randomization`` are the
    Table 6 / Table 7 tables (:class:`BalanceRewards`, :class:`BalanceRandomization`)."""

    kp: float = 6.0
    kv: float = 0.15
    action: ActionConfig = None  # type: ignore[assignment]  (set in __post_init__: scale 0.05)
    episode_s: float = 10.0
    eval_cap_s: float = 20.0
    reset_settle_s: float = 0.0
    ball: str = "train"
    plate_half: float = 0.06
    plate_half_thickness: float = 0.0025
    hand_tilt_bias: tuple[float, float] = (0.0, 0.0)
    joint_offset_targets: bool = False
    reward_dt: bool = True
    timestep: float = 0.01
    substeps: int = 5
    taxel_sites: bool = False
    collide: str = "tips"
    randomization: BalanceRandomization = field(default_factory=BalanceRandomization)
    rewards: BalanceRewards = field(default_factory=BalanceRewards)

    def __post_init__(self):
        if self.action is None:
            self.action = ActionConfig(scale=0.05, alpha=0.5)

    def validate(self) -> None:
        super().validate()
        r = self.randomization
        if self.collide not in COLLIDE:
            raise ValueError(f"BalanceConfig collide: expected one of {COLLIDE}, got {self.collide!r}")
        if self.ball not in BALLS:
            raise ValueError(f"BalanceConfig ball: expected one of {sorted(BALLS)}, got {self.ball!r}")
        if not 0 < r.ball_offset * r.ball_offset_scale < self.plate_half:
            raise ValueError("BalanceConfig randomization.ball_offset × ball_offset_scale: expected an offset inside "
                             f"the plate (< {self.plate_half} m), got {r.ball_offset * r.ball_offset_scale}")


def _yaw_rel(q: torch.Tensor) -> torch.Tensor:
    """Yaw (rad, about world z) of unit quaternions ``q (N, 4)`` (w, x, y, z) w.r.t. identity."""
    w, x, y, z = q.unbind(-1)
    return torch.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


class BalanceTask(Task):
    """Ball balancing on ``mujoco.batch`` (module docstring)."""

    name = "balance"
    Config = BalanceConfig
    outputs = ("geom_xpos", "geom_xmat")

    def __init__(self, cfg: BalanceConfig):
        cfg.validate()
        self.ball_spec = BALLS[cfg.ball]
        if cfg.ball != "train":
            cfg.episode_s = cfg.eval_cap_s
        super().__init__(cfg)

    # ---- scene -----------------------------------------------------------------------------
    def build_scene(self):
        c = self.cfg
        spec = self.hand_spec(base_pos=(0.0, 0.0, BASE_Z), base_quat=tuple(hand_quat(SUPPORT_PITCH)), sense="plate",
                              taxel_sites=c.taxel_sites)
        if c.collide == "tips":
            limit_collisions_to_tips(spec)
        return build_balance_spec(spec, self.ball_spec, c.plate_half, c.plate_half_thickness,
                                  0.5 * (c.randomization.plate_mass[0] + c.randomization.plate_mass[1]))

    def setup(self) -> None:
        import mujoco
        import numpy as np

        m = self.model
        self.palm_id = m.body("palm").id
        self.plate_id, self.ball_id = m.body("plate").id, m.body("ball").id
        self.plate_geom, self.ball_geom = m.geom("plate").id, m.geom("ball").id
        self.plate_q = int(m.jnt_qposadr[m.joint("plate").id])
        self.plate_v = int(m.jnt_dofadr[m.joint("plate").id])
        self.ball_q = int(m.jnt_qposadr[m.joint("ball").id])
        self.ball_v = int(m.jnt_dofadr[m.joint("ball").id])
        self.hand_geoms = torch.from_numpy(hand_geom_ids(m).astype(np.int64))
        self.palm_quat0 = torch.from_numpy(m.body_quat[self.palm_id].copy())
        self.plate_inertia0 = torch.from_numpy(m.body_inertia[self.plate_id].copy())
        self.plate_mass0 = float(m.body_mass[self.plate_id])
        self.ball_inertia0 = torch.from_numpy(m.body_inertia[self.ball_id].copy())
        self.ball_mass0 = float(m.body_mass[self.ball_id])
        geo = support_check(SUPPORT_Q, SUPPORT_PITCH, self.cfg.plate_half)
        self.q_support = torch.from_numpy(SUPPORT_Q.copy())
        t = self.cfg.plate_half_thickness
        self.plate_default = torch.tensor([geo["centre"][0], geo["centre"][1], geo["height"] + t], dtype=torch.float64)
        self.plate_top0 = float(geo["height"] + 2 * t)
        # tip geoms whose highest point bounds the plate's underside at reset
        names = [f"pad/{f}_tip/{k}" for f in TIP_FINGERS for k in (0, 1)] + [f"shield/{f}_tip" for f in TIP_FINGERS]
        self.tip_geoms = torch.tensor([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n) for n in names])
        self.tip_types = torch.from_numpy(m.geom_type[self.tip_geoms.numpy()].copy())
        self.tip_sizes = torch.from_numpy(m.geom_size[self.tip_geoms.numpy()].copy())
        self._ball_offset = torch.zeros(self.num_envs, 2, dtype=torch.float64)

    # ---- reset -----------------------------------------------------------------------------
    def _tips_top(self, ids: torch.Tensor) -> torch.Tensor:
        """Highest world z of the fingertip geoms ``(len(ids),)`` (after kinematics)."""
        import mujoco

        pos = self.backend.read("geom_xpos")[ids][:, self.tip_geoms]          # (n, G, 3)
        rz = self.backend.read("geom_xmat")[ids][:, self.tip_geoms, 6:9]      # third row of R: (n, G, 3)
        s = self.tip_sizes.unsqueeze(0)
        ell = self.tip_types == int(mujoco.mjtGeom.mjGEOM_ELLIPSOID)
        ext = torch.where(ell, ((rz * s) ** 2).sum(-1).sqrt(), (rz.abs() * s).sum(-1))
        return (pos[..., 2] + ext).amax(-1)

    def reset_envs(self, ids: torch.Tensor) -> torch.Tensor:
        c, n, b = self.cfg, len(ids), self.backend
        r = c.randomization
        rnd = c.randomize
        u = (lambda shape, lo, hi: self.draw(shape, lo, hi)) if rnd else (
            lambda shape, lo, hi: torch.full(shape if isinstance(shape, tuple) else (shape,), 0.5 * (lo + hi),
                                             dtype=torch.float64))
        # hand tilt (roll about x, pitch about y) of the fixed base
        roll, pitch = u(n, -r.hand_tilt, r.hand_tilt), u(n, -r.hand_tilt, r.hand_tilt)
        roll, pitch = roll + float(c.hand_tilt_bias[0]), pitch + float(c.hand_tilt_bias[1])
        qr = torch.stack([torch.cos(roll / 2), torch.sin(roll / 2), 0 * roll, 0 * roll], -1)
        qp = torch.stack([torch.cos(pitch / 2), 0 * pitch, torch.sin(pitch / 2), 0 * pitch], -1)
        # (a fixed base's small rotation leaves mj_setConst's constants as they are)
        b.set_field("body_quat", quat_mul_t(quat_mul_t(qr, qp), self.palm_quat0.expand(n, 4)), ids=ids,
                    index=self.palm_id, set_const=False)
        # hand joints
        q0 = self.q_support + u((n, 16), -r.joint_offset, r.joint_offset)
        q0 = torch.minimum(torch.maximum(q0, self.q_lower), self.q_upper)
        b.qpos[ids.unsqueeze(1), self.qpos_ids.unsqueeze(0)] = q0
        # masses and frictions (the ranges' midpoints without randomization)
        mp = u(n, *r.plate_mass)
        b.set_field("body_mass", mp, ids=ids, index=self.plate_id, set_const=False)
        b.set_field("body_inertia", self.plate_inertia0 * (mp / self.plate_mass0).unsqueeze(-1), ids=ids,
                    index=self.plate_id, set_const=False)
        b.set_field("geom_friction", u(n, *r.plate_friction), ids=ids, index=(self.plate_geom, 0))
        hf = u(n, *r.hand_friction)
        b.set_field("geom_friction", hf.unsqueeze(-1).expand(n, len(self.hand_geoms)), ids=ids,
                    index=(self.hand_geoms, 0))
        if c.ball == "train":
            mb = u(n, *r.ball_mass)
            b.set_field("body_mass", mb, ids=ids, index=self.ball_id, set_const=False)
            b.set_field("body_inertia", self.ball_inertia0 * (mb / self.ball_mass0).unsqueeze(-1), ids=ids,
                        index=self.ball_id, set_const=False)
            b.set_field("geom_friction", u(n, *r.ball_friction), ids=ids, index=(self.ball_geom, 0))
        b.set_const(ids)  # masses and inertias -> derived constants, once
        # the plate level just above the highest fingertip, the ball on it
        b.qpos[ids, self.plate_q:self.plate_q + 7] = torch.tensor([0, 0, 1.0, 1, 0, 0, 0], dtype=torch.float64)
        b.forward(ids)
        top = self._tips_top(ids)
        pxy = self.plate_default[:2] + u((n, 2), -r.plate_offset, r.plate_offset)
        t = c.plate_half_thickness
        plate = torch.cat([pxy, (top + t + 2e-4).unsqueeze(-1),
                           torch.tensor([1.0, 0, 0, 0], dtype=torch.float64).expand(n, 4)], -1)
        b.qpos[ids, self.plate_q:self.plate_q + 7] = plate
        # the ball waits on the floor, away from the hand, until post_settle puts it on the plate
        park = torch.tensor([0.3, 0.0, self.ball_spec.radius, 1.0, 0, 0, 0], dtype=torch.float64)
        b.qpos[ids, self.ball_q:self.ball_q + 7] = park
        b.qvel[ids] = 0.0
        off = r.ball_offset * r.ball_offset_scale
        self._ball_offset[ids] = u((n, 2), -off, off) if rnd else torch.zeros(n, 2, dtype=torch.float64)
        if c.joint_offset_targets:
            return q0
        return self.q_support.expand(n, 16).clone()

    def post_settle(self, ids: torch.Tensor) -> None:
        """Put the ball at rest on the settled plate, at its drawn offset in the plate's frame."""
        b, n = self.backend, len(ids)
        r, t = self.ball_spec.radius, self.cfg.plate_half_thickness
        local = torch.cat([self._ball_offset[ids], torch.full((n, 1), t + r + 2e-4, dtype=torch.float64)], -1)
        pq = b.qpos[ids, self.plate_q + 3:self.plate_q + 7]
        pos = b.qpos[ids, self.plate_q:self.plate_q + 3] + quat_rotate_t(pq, local)
        b.qpos[ids, self.ball_q:self.ball_q + 7] = torch.cat(
            [pos, torch.tensor([1.0, 0, 0, 0], dtype=torch.float64).expand(n, 4)], -1)
        b.qvel[ids, self.ball_v:self.ball_v + 6] = 0.0

    # ---- state -----------------------------------------------------------------------------
    def plate_pos(self):
        return self.backend.qpos[:, self.plate_q:self.plate_q + 3]

    def plate_quat(self):
        return self.backend.qpos[:, self.plate_q + 3:self.plate_q + 7]

    def plate_linvel(self):
        return self.backend.qvel[:, self.plate_v:self.plate_v + 3]

    def plate_angvel(self):
        """World-frame angular velocity (MuJoCo's free-joint qvel holds it in the body frame)."""
        return quat_rotate_t(self.plate_quat(), self.backend.qvel[:, self.plate_v + 3:self.plate_v + 6])

    def ball_pos(self):
        return self.backend.qpos[:, self.ball_q:self.ball_q + 3]

    def ball_linvel(self):
        return self.backend.qvel[:, self.ball_v:self.ball_v + 3]

    def goal_offset(self) -> torch.Tensor:
        """Ball − plate centre in the plate's frame ``(N, 3)`` (m); x, y lie in the plate plane."""
        qc = self.plate_quat() * torch.tensor([1.0, -1, -1, -1], dtype=torch.float64)
        return quat_rotate_t(qc, self.ball_pos() - self.plate_pos())

    def goal_velocity(self) -> torch.Tensor:
        """Time derivative of :meth:`goal_offset` ``(N, 3)`` (m/s): the ball's velocity relative
        to the plate centre, in the plate's (moving) frame,
        ``d/dt [Rᵀ (p_b − p_p)] = Rᵀ (v_b − v_p) − ω_p × r``, with ``r`` the plate-frame offset and
        ``ω_p`` the plate's angular velocity in its own frame (MuJoCo's free-joint qvel)."""
        qc = self.plate_quat() * torch.tensor([1.0, -1, -1, -1], dtype=torch.float64)
        rel = quat_rotate_t(qc, self.ball_linvel() - self.plate_linvel())
        w_local = self.backend.qvel[:, self.plate_v + 3:self.plate_v + 6]
        return rel - torch.cross(w_local, self.goal_offset(), dim=-1)

    def probe_state(self) -> dict[str, torch.Tensor]:
        """What the latent analysis decodes (paper §5): the ball's position and velocity in the
        plate's xy-plane, plate frame, relative to the plate centre; ``{name: (N,)}`` in m, m/s."""
        p, v = self.goal_offset(), self.goal_velocity()
        return {"ball_x": p[:, 0], "ball_y": p[:, 1], "ball_vx": v[:, 0], "ball_vy": v[:, 1]}

    def task_variables(self) -> dict[str, torch.Tensor]:
        """Per-episode task variables of every environment, read from the simulated model
        ``{name: (N,)}``: ball/plate mass (kg), ball/plate/hand sliding friction, and the ball's
        drawn initial offset on the plate (m, plate frame)."""
        b = self.backend
        return {"ball_mass": torch.as_tensor(b.field("body_mass")[:, self.ball_id].copy()),
                "plate_mass": torch.as_tensor(b.field("body_mass")[:, self.plate_id].copy()),
                "ball_friction": torch.as_tensor(b.field("geom_friction")[:, self.ball_geom, 0].copy()),
                "plate_friction": torch.as_tensor(b.field("geom_friction")[:, self.plate_geom, 0].copy()),
                "hand_friction": torch.as_tensor(b.field("geom_friction")[:, int(self.hand_geoms[0]), 0].copy()),
                "ball_x0": self._ball_offset[:, 0].clone(), "ball_y0": self._ball_offset[:, 1].clone()}

    def ball_fallen(self) -> torch.Tensor:
        return self.ball_pos()[:, 2] < self.plate_top0 - self.ball_spec.radius

    # ---- hooks -----------------------------------------------------------------------------
    def privileged(self) -> torch.Tensor:
        return torch.cat([self.plate_pos(), self.plate_quat(), self.plate_linvel(), self.plate_angvel(),
                          self.ball_pos(), self.ball_linvel(), self.ball_pos() - self.plate_pos()], -1)

    def teacher_state(self) -> torch.Tensor:
        """The critic's privileged terms and the ball's offset and velocity relative to the
        plate centre in the plate frame (:meth:`goal_offset`, :meth:`goal_velocity`): ``(N, 28)``."""
        return torch.cat([self.privileged(), self.goal_offset(), self.goal_velocity()], -1)

    def privileged_layout(self) -> list[str]:
        out = []
        for name, axes in (("plate_pos", "xyz"), ("plate_quat", "wxyz"), ("plate_linvel", "xyz"),
                           ("plate_angvel", "xyz"), ("ball_pos", "xyz"), ("ball_linvel", "xyz"),
                           ("goal_distance", "xyz")):
            out += [f"{name}/{a}" for a in axes]
        return out

    def terminated(self) -> torch.Tensor:
        return self.ball_fallen()

    def episode_metrics(self, ids: torch.Tensor) -> dict[str, float]:
        fell = self.ball_fallen()[ids]
        t = self.episode_length_buf[ids].double() * self.control_dt
        t = torch.where(fell, t, torch.full_like(t, self.cfg.episode_s))
        return {"time_to_fall_s": float(t.mean()), "fell": float(fell.double().mean())}



# ---- reward terms (Table 6; the table is BalanceRewards) -------------------------------------
def goal_distance(task: BalanceTask, scale: float) -> torch.Tensor:
    """``exp(−‖d‖ / scale)``, ``d`` the ball's offset from the plate centre in the plate's plane."""
    return torch.exp(-task.goal_offset()[:, :2].norm(dim=-1) / scale)


def plate_contact(task: BalanceTask, scale: float) -> torch.Tensor:
    """``Σ_i 1(‖f_i‖ > scale)`` over the observed modules (true world-frame force, N)."""
    return (task.contact.force_w.norm(dim=-1) > scale).sum(-1).to(torch.float64)


def ball_plate_velocity(task: BalanceTask, scale: float) -> torch.Tensor:
    """``tanh(‖v_ball − v_plate‖ / scale)`` (world-frame linear velocities, m/s)."""
    return torch.tanh((task.ball_linvel() - task.plate_linvel()).norm(dim=-1) / scale)


def plate_position(task: BalanceTask, scale: float) -> torch.Tensor:
    """``tanh(‖p_plate − p_plate,default‖ / scale)`` (m)."""
    return torch.tanh((task.plate_pos() - task.plate_default).norm(dim=-1) / scale)


def plate_yaw(task: BalanceTask, scale: float) -> torch.Tensor:
    """``tanh(|yaw of the plate w.r.t. its default| / scale)`` (rad)."""
    return torch.tanh(_yaw_rel(task.plate_quat()).abs() / scale)


def ball_fallen(task: BalanceTask, scale=None) -> torch.Tensor:
    """``1(ball fallen)`` (:meth:`BalanceTask.ball_fallen`)."""
    return task.ball_fallen().to(torch.float64)


def action_diff(task: BalanceTask, scale: float) -> torch.Tensor:
    """``tanh(‖a_t − a_{t−1}‖² / scale)`` (clipped actions)."""
    return torch.tanh(((task.actions - task.prev_actions) ** 2).sum(-1) / scale)


#: term name -> function of the task and the row's scale (BalanceTask.reward_functions)
REWARD_FUNCTIONS = {f.__name__: f for f in (goal_distance, plate_contact, ball_plate_velocity, plate_position,
                                            plate_yaw, ball_fallen, action_diff)}
BalanceTask.reward_functions = REWARD_FUNCTIONS
