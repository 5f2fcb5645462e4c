"""Peg-in-hole insertion (paper Sec. 4, App. D–F): the hand holds a peg above a hole and inserts it.

Scene: :mod:`.insertion_scene` (hand palm-down, one peg body with six heads, one hole body with
six wall sets; each environment's shape is the collidable one). Reset: the stored grasp of
the environment's shape (:mod:`.grasp`: held by contact and friction only), then the paper's
noise. Control 20 Hz (5 ms × 10), PD P 3.0 / D 0.1, actions scaled 0.03 (shared pipeline).

Frames: world ``W`` (``z`` up); peg frame ``P`` at the head's bottom centre, ``z`` up its axis;
hole frame ``H`` at the centre of the hole's floor. ``p_peg`` is ``P``'s origin in ``W``,
``p_goal`` is ``H``'s origin (the peg is fully inserted when they coincide), ``r_goal =
p_goal − p_peg``, ``d_goal = ‖r_goal‖``.

Critic privileged terms (Table 5), 11 values: ``p_peg`` (3, m), peg quaternion (4, w x y z),
``r_goal`` (3, m), goal reached ``1(d_goal ≤ ε)`` (1).

Rewards (Table 6, weights as printed; penalties carry negative weights):

=====================  ===================================================  ========
goal_distance          ``exp(−0.5 (d_goal / 0.015))``  (printed without a     +1.0
                       square, unlike its neighbours: kept as printed)
goal_reached           ``1(d_goal ≤ ε)``, once per episode (first step only;   +400.0
                       with ``goal_needs_hold``, only while the peg is held)
good_contact           ``Σ_i 1(‖f_i‖ ≥ 1.0 N)`` over the observed modules     +0.25
rotation_deviation     ``1 − exp(−0.5 (θ / 0.6)²)``, θ the tilt of the        −1.0
                       peg's axis from world ``z`` (rad)
hand_pose_deviation    ``1 − exp(−0.5 (‖q − q_default‖ / 0.2)²)``,            −1.0
                       ``q_default`` the stored grasp's joint angles
=====================  ===================================================  ========

Two rows are not the paper's and are off (weight 0) unless a run turns them on: ``lost_grasp``
``1(dropped or released)`` on the step that ends the episode so, and ``yaw_alignment``
``exp(−0.5 (e / 0.2)²)``, ``e`` the peg's yaw off the nearest orientation that fits its hole
(:meth:`InsertionTask.yaw_error`). The teacher → student recipe gives them to the privileged
teacher only (``RecipeConfig.teacher_overrides``): under Table 6 alone a teacher learned to
let the peg slide down (0.5 s insertions) and never to turn it, failing every peg that did
not start aligned (diamond, square, triangle ≤ 0.1 at full yaw range). The students are
trained and fine-tuned under Table 6 as printed.

The table is data: ``cfg.rewards`` (:class:`InsertionRewards`: signed weight and kernel scale
per term — 0.015, 1.0 N, 0.6, 0.2 above), saved in ``task.yaml`` and overridable (``--set
rewards.goal_reached.weight=100``); the terms are the small functions at the end of this
module (:data:`REWARD_FUNCTIONS`), which read the state only: the first-reach and success
bookkeeping is :meth:`InsertionTask.update_episode_state`.

``f_i`` is the true (noise-free, full 3D) contact force on module ``i``. ``ε`` = 3 mm: inside
the hole the head's centre is at most the clearance (≤ 1.8 mm) off the axis, so ``d ≤ ε``
means the head's bottom is within ~3 mm of the floor: it reached the bottom.

Randomization (Table 7, insertion part, ``cfg.randomization``: :class:`InsertionRandomization`;
the general part — gains, noise, delays — is the
shared pipeline's):

=================================  ============================================================
peg mass                           U(0.03, 0.04) kg (inertia scaled from the shape's own)
peg friction static; dynamic       U(0.2, 0.4); U(0.1, 0.2)
hole friction static; dynamic      U(0.3, 0.5); U(0.1, 0.3)
hand friction static; dynamic      U(0.5, 0.7); U(0.3, 0.5)
peg initial roll & pitch           + U(−0.2, 0.2) rad, about world x, y, at the grasp pivot
peg initial yaw                    U(0, 2π), drawn as the same U(−π, π): the peg's yaw in the
                                   world, 0 aligned with the hole; turned about the peg's own
                                   axis (the handle is a cylinder: the grasp's contacts do not
                                   move)
hand initial position              + U(−0.5, 0.5) cm per axis (the palm body, per simulation)
hand initial roll & pitch          + U(−0.02, 0.02) rad
hand initial DOF pos               + U(−0.05, 0.05) rad, on the initial joint *targets*
=================================  ============================================================

Every draw goes through :meth:`Task.draw`: under a curriculum (``Task.set_difficulty(s)``)
each range shrinks to ``s`` times its half-width about its midpoint, so ``s = 0`` is the
nominal reset with the peg's head aligned with its hole (yaw 0 is the midpoint of U(−π, π)).

Friction: MuJoCo has one sliding coefficient per contact (the binding decision: the dynamic
value is used; the static one is sampled and logged only). IsaacLab (the paper's simulator,
PhysX) combines two materials by their *average*; MuJoCo takes the *maximum* of the two geoms.
To get the average, the peg's own geoms get a coefficient below every partner's (0.01) and
each partner carries the pair's mean: hand geoms ``(μ_peg + μ_hand)/2``, hole geoms
``(μ_peg + μ_hole)/2``. The hand's DOF noise goes on the targets, not the angles: adding
0.05 rad to a closed finger's angle would push its pad up to ~5 mm into the handle; the
joints start at the stored grasp and settle on the noisy targets during the shared reset
settle (``reset_settle_s`` = 0.2 s, targets held) before the episode starts.

Success: goal reached while the peg is held (≥ 2 fingertip modules in contact, so dropping
the peg into the hole does not count); the episode then ends (``terminate_on_success``).
Failure: the peg dropped (its grasp pivot more than ``drop_distance`` from where the grasp
holds it, relative to the palm, or tilted more than ``drop_tilt``), or released: held by
fewer than ``hold_modules`` tip modules for ``release_s`` (0.25 s) in a row.

Decision (``goal_needs_hold``, default on): the goal bonus is paid only when the goal is
reached while held. As printed, ``1(d ≤ ε)`` pays 400 for a peg that is let go above the hole
and falls in (measured: an untrained teacher's episodes reached the goal in ~25 % of episodes
and succeeded in 2–4 %, the rest by opening the fingers), which is the opposite of the task
("keep the grasp and insert"); ``goal_needs_hold=false`` restores the printed term. Completion time: the
time of the first success. Episode cap ``episode_s`` = 10 s for training (the paper gives none);
the evaluation protocol (:func:`copskin.rl.protocol.protocol_for`) runs its trials with
``episode_s = eval_cap_s`` (30 s: the paper's completion times reach 27 s).

Teacher state (:meth:`InsertionTask.teacher_state`, 24): the privileged terms, the yaw error
to the nearest orientation that fits the hole, the shape one-hot, the peg's velocities.
``taxel_sites=False`` (default): the model carries no taxel sites (the CoP pipeline reads the
module frames only; ``True`` adds the 368 sites for rendering).

``hand_lift=True`` (scripted checks only) puts the palm on a vertical servoed slide.

``collide="grasp"`` (default, :mod:`.insertion_scene`): the unused shapes' walls are parked at
the body level and the fixed hand skips the table and hole it cannot reach; the physics is
the same as ``collide="all"`` (the scene before) bit for bit, 3–6 % cheaper
(``benchmarks/insertion_physics.py``).

Pegs and hole (:mod:`.shapes`): the heads have an 8 mm chamfered tip (``chamfer``; 0 restores
the straight prisms), so that the rim turns a misaligned head into its hole; the hole has an
8 mm lead-in (``lead_in``: its mouth a 6 mm deep funnel, 8 mm wider on every side; 0 restores
the plain hole), which guides a head the reset's hand and tilt noise put 4–10 mm off the axis
(docs/insertion.md).

Variants: ``init="ood"``: the peg starts ``ood_shift`` (10 mm) higher along its own axis in
the grasp (the fingers hold it lower on the handle), so the hand must move it further down
(the paper's OOD trials: "more movements are required to shift the peg downwards");
``taxel_mask=0.4``: the shared observation pipeline drops 40 % of the raw taxels
(``cop_to_taxels`` → mask → ``taxels_to_cop``) every step for every representation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import torch

from copskin.robot.dynamics import hand_geom_ids

from . import shapes as S
from .actions import ActionConfig
from .base import Task
from .config import Randomization, RewardTermCfg, TaskConfig, reward_term
from .grasp import GRASP_FILE, load_grasps, peg_pose_from_palm
from .insertion_scene import (LIFT_KP, SceneIds, add_hand_lift, add_objects, hand_options, select_shapes,
                              shape_mass_properties)
from .quat import peg_tilt, quat_mul_t, quat_rotate_t, rpy_quat_t

__all__ = ["InsertionConfig", "InsertionRewards", "InsertionRandomization", "InsertionTask", "REWARD_FUNCTIONS", "SHAPES",
           "tip_modules", "goal_reached_at", "bore_height_limit", "goal_height_limit", "held_by", "peg_left_grasp", "released"]

SHAPES = S.SHAPES


@dataclass
class InsertionRewards:
    """Table 6, peg-in-hole insertion: ``weight`` signed (penalties negative), ``scale`` the
    kernel scale of the term's function (:data:`REWARD_FUNCTIONS`, module docstring)."""

    goal_distance: RewardTermCfg = reward_term(1.0, 0.015)         # exp(−0.5 (d / scale)), m
    goal_reached: RewardTermCfg = reward_term(400.0)               # 1(d ≤ ε), first time only
    good_contact: RewardTermCfg = reward_term(0.25, 1.0)           # Σ 1(‖f_i‖ ≥ scale), N
    rotation_deviation: RewardTermCfg = reward_term(-1.0, 0.6)     # 1 − exp(−0.5 (θ / scale)²), rad
    hand_pose_deviation: RewardTermCfg = reward_term(-1.0, 0.2)    # 1 − exp(−0.5 (‖Δq‖ / scale)²), rad
    #: not in Table 6 (weight 0: off): a shaping term for a privileged teacher only
    yaw_alignment: RewardTermCfg = reward_term(0.0, 0.2)           # exp(−0.5 (e_yaw / scale)²), rad
    #: not in Table 6 (weight 0: off): a privileged teacher's penalty for losing the peg
    lost_grasp: RewardTermCfg = reward_term(0.0)                   # 1(dropped or released), at the end


@dataclass
class InsertionRandomization(Randomization):
    """Table 7, peg-in-hole insertion (module docstring), per episode. Pairs ``(lo, hi)``:
    ``U(lo, hi)``; numbers ``a``: offsets ``+U(−a, a)`` (m, rad). Both friction ranges are
    sampled, the dynamic one is simulated (the static one is logged only)."""

    peg_mass: tuple[float, float] = (0.03, 0.04)                   # kg
    peg_friction_static: tuple[float, float] = (0.2, 0.4)
    peg_friction: tuple[float, float] = (0.1, 0.2)
    peg_tilt: float = 0.2                                          # rad, roll and pitch at the pivot
    peg_yaw: tuple[float, float] = (-math.pi, math.pi)             # rad, the peg's world yaw (≡ U(0, 2π))
    hole_friction_static: tuple[float, float] = (0.3, 0.5)
    hole_friction: tuple[float, float] = (0.1, 0.3)
    hand_friction_static: tuple[float, float] = (0.5, 0.7)
    hand_friction: tuple[float, float] = (0.3, 0.5)
    hand_pos: float = 0.005                                        # m, per axis
    hand_tilt: float = 0.02                                        # rad, roll and pitch
    hand_dof: float = 0.05                                         # rad, on the initial targets

    def validate(self, owner: str = "InsertionConfig") -> None:
        super().validate(owner)
        for k in ("peg_mass", "peg_friction", "hole_friction", "hand_friction", "peg_friction_static",
                  "hole_friction_static", "hand_friction_static", "peg_yaw"):
            lo, hi = getattr(self, k)
            if not lo <= hi or (k != "peg_yaw" and lo <= 0):
                raise ValueError(f"{owner} randomization.{k}: expected 0 < lo <= hi, got {(lo, hi)}")
        for k in ("peg_tilt", "hand_pos", "hand_tilt", "hand_dof"):
            if not getattr(self, k) >= 0:
                raise ValueError(f"{owner} randomization.{k}: expected a half-range >= 0, got {getattr(self, k)}")


@dataclass
class InsertionConfig(TaskConfig):
    """Insertion settings (module docstring); lengths m, angles rad; ``rewards`` and
    ``randomization`` are the Table 6 / Table 7 tables (:class:`InsertionRewards`,
    :class:`InsertionRandomization`)."""

    kp: float = 3.0
    kv: float = 0.1
    action: ActionConfig = field(default_factory=lambda: ActionConfig(scale=0.03))
    episode_s: float = 10.0
    eval_cap_s: float = 30.0
    reset_settle_s: float = 0.2
    shape: str = "all"
    init: str = "nominal"
    ood_shift: float = 0.010
    goal_eps: float = 0.003
    goal_in_bore: bool = False
    terminate_on_success: bool = True
    hold_modules: int = 2
    goal_needs_hold: bool = True
    release_s: float = 0.25
    drop_distance: float = 0.05
    drop_tilt: float = 1.0
    grasp_file: str = ""
    hand_lift: bool = False
    taxel_sites: bool = False
    chamfer: float = S.CHAMFER_HEIGHT
    lead_in: float = 0.008
    collide: str = "grasp"
    #: MuJoCo Warp's capacities per world (0 there: its guess, 48 contacts, too few here): a peg
    #: in its hole passes the broad phase with each of the hole's walls and lead-in pieces
    #: (measured on Warp's CPU device, 3 worlds carried into their holes: 149 candidate pairs
    #: for the 3 worlds, 21 contacts, 45 rows in a world; 6 worlds of random actions: 155
    #: candidates, 14 contacts and 58 rows in a world); a world that overflows is flagged diverged
    warp_nconmax: int = 128
    warp_njmax: int = 256
    randomization: InsertionRandomization = field(default_factory=InsertionRandomization)
    rewards: InsertionRewards = field(default_factory=InsertionRewards)

    def validate(self) -> None:
        super().validate()
        if self.shape != "all" and self.shape not in S.SHAPES:
            raise ValueError(f"InsertionConfig shape: expected 'all' or one of {S.SHAPES}, got {self.shape!r}")
        if self.init not in ("nominal", "ood"):
            raise ValueError(f"InsertionConfig init: expected 'nominal' or 'ood', got {self.init!r}")
        if not self.eval_cap_s > 0:
            raise ValueError(f"InsertionConfig eval_cap_s: expected a positive duration (s), got {self.eval_cap_s}")
        if not self.goal_eps > 0:
            raise ValueError(f"InsertionConfig goal_eps: expected a positive distance (m), got {self.goal_eps}")
        if not isinstance(self.goal_in_bore, bool):
            raise ValueError(f"InsertionConfig goal_in_bore: expected a bool, got {self.goal_in_bore!r}")
        if not 0.0 <= self.chamfer < S.HEAD_HEIGHT:
            raise ValueError(f"InsertionConfig chamfer: expected 0 <= chamfer < {S.HEAD_HEIGHT} m (the head's "
                             f"height), got {self.chamfer}")
        if not 0.0 <= self.lead_in < S.WALL:
            raise ValueError(f"InsertionConfig lead_in: expected 0 <= lead_in < {S.WALL} m (the wall's "
                             f"thickness), got {self.lead_in}")
        if not self.release_s >= 0:
            raise ValueError(f"InsertionConfig release_s: expected a duration >= 0 (s), got {self.release_s}")
        if not self.ood_shift >= 0:
            raise ValueError(f"InsertionConfig ood_shift: expected a shift >= 0 (m), got {self.ood_shift}")

    def shape_of_env(self, i: int) -> str:
        """Environment ``i``'s shape: ``shape``, or with ``"all"`` the shapes in turn (i mod 6)."""
        return S.SHAPES[i % len(S.SHAPES)] if self.shape == "all" else self.shape


class InsertionTask(Task):
    """The insertion task (module docstring)."""

    name = "insertion"
    Config = InsertionConfig

    # ---- scene -----------------------------------------------------------------------------
    def build_scene(self):
        import dataclasses

        self.grasps, self.scene_cfg = load_grasps(self.cfg.grasp_file or GRASP_FILE)
        self.scene_cfg = dataclasses.replace(self.scene_cfg, chamfer=float(self.cfg.chamfer),
                                             lead_in=float(self.cfg.lead_in))
        missing = [s for s in S.SHAPES if s not in self.grasps]
        if missing:
            raise ValueError(f"InsertionTask: the grasp file lacks shapes {missing}")
        if abs(self.scene_cfg.timestep - self.cfg.timestep) > 1e-12 or self.scene_cfg.kp != self.cfg.kp \
                or self.scene_cfg.kv != self.cfg.kv:
            raise ValueError("InsertionConfig timestep/kp/kv: the stored grasps were found with timestep "
                             f"{self.scene_cfg.timestep}, kp {self.scene_cfg.kp}, kv {self.scene_cfg.kv}")
        spec = self.hand_spec(**hand_options(self.scene_cfg), taxel_sites=self.cfg.taxel_sites)
        if self.cfg.hand_lift:
            add_hand_lift(spec)
        r = self.cfg.randomization
        return add_objects(spec, self.scene_cfg, collide=self.cfg.collide,
                           palm_motion=None if self.cfg.hand_lift else (r.hand_pos, math.sqrt(2) * r.hand_tilt))

    def setup(self) -> None:
        m = self.model
        self.ids = ids = SceneIds.of(m)
        N = self.num_envs
        self.shape_names = [self.cfg.shape_of_env(i) for i in range(N)]
        self.shape_index = torch.tensor([S.SHAPES.index(s) for s in self.shape_names])
        self.shape_onehot = torch.nn.functional.one_hot(self.shape_index, len(S.SHAPES)).to(torch.float64)
        self.sym_period = torch.tensor([S.SYMMETRY[s] for s in self.shape_names], dtype=torch.float64)
        self.lift = None
        if self.cfg.hand_lift:
            self.lift = (int(m.jnt_qposadr[m.joint("palm/lift").id]), m.actuator("palm/lift").id)
            self.backend.ctrl[:, self.lift[1]] = self.lift_offset()
        # MuJoCo Warp fixes collision bits for all worlds: there the unused shapes are parked
        # out of reach instead (select_shapes; the same contacts for the shape in play)
        select_shapes(self.backend.batch, m, ids, self.shape_names, masses=np.mean(self.cfg.randomization.peg_mass),
                      density=self.scene_cfg.peg_density, chamfer=self.scene_cfg.chamfer,
                      park=self.cfg.backend == "warp")
        # a renderer draws with the compiled model, not a simulation's: show environment 0's
        # shape there (visual only; the simulations' collision bits are per simulation)
        for s in S.SHAPES:
            for g in np.concatenate([[ids.head_geoms[s]], ids.wall_geoms[s]]):
                m.geom_rgba[g, 3] = 1.0 if s == self.shape_names[0] else 0.0
        self.palm_pos0 = torch.from_numpy(m.body_pos[ids.palm_body].copy())
        self.palm_quat0 = torch.from_numpy(m.body_quat[ids.palm_body].copy())
        g = [self.grasps[s].arrays() for s in S.SHAPES]
        self.g_targets = torch.tensor(np.stack([x[0] for x in g]))
        self.g_qpos = torch.tensor(np.stack([x[1] for x in g]))
        self.g_pos_b = torch.tensor(np.stack([x[2] for x in g]))
        self.g_quat_b = torch.tensor(np.stack([x[3] for x in g]))
        self.g_pivot = torch.tensor(np.stack([x[4] for x in g]))
        # the peg's world yaw in each stored grasp (nominal palm): the angle of its x axis
        qw = quat_mul_t(self.palm_quat0.expand(len(S.SHAPES), 4), self.g_quat_b)
        xw = quat_rotate_t(qw, torch.tensor([1.0, 0.0, 0.0], dtype=torch.float64).expand(len(S.SHAPES), 3))
        self.g_yaw = torch.atan2(xw[:, 1], xw[:, 0])
        # the hole of each shape lies under that shape's nominal grasp
        hole = np.zeros((len(S.SHAPES), 3))
        for k, s in enumerate(S.SHAPES):
            pos, _ = peg_pose_from_palm(self.palm_pos0.numpy(), self.palm_quat0.numpy(), g[k][2], g[k][3])
            hole[k] = (pos[0], pos[1], self.scene_cfg.hole_floor)
        self.hole_pos = torch.from_numpy(hole)[self.shape_index]  # (N, 3) = p_goal
        self.backend.field("body_pos")[:, ids.hole_body] = self.hole_pos.numpy()
        self.backend.set_const()

        self.mass_props = [shape_mass_properties(s, self.scene_cfg.peg_density, self.scene_cfg.chamfer) for s in S.SHAPES]
        self.hand_geoms = torch.from_numpy(hand_geom_ids(m))
        self.hole_geoms = torch.from_numpy(np.array([m.geom("hole/floor").id]
                                                    + [int(x) for s in S.SHAPES for x in ids.wall_geoms[s]]))
        self.peg_geoms = torch.from_numpy(np.array([m.geom("peg/handle").id]
                                                   + [ids.head_geoms[s] for s in S.SHAPES]))
        z = lambda dtype=torch.float64: torch.zeros(N, dtype=dtype)  # noqa: E731
        self.reached_once, self.first_reached, self.success_flag = z(torch.bool), z(torch.bool), z(torch.bool)
        self.unheld_steps = z(torch.long)
        self.success_time = torch.full((N,), float("nan"), dtype=torch.float64)
        self.last_success = z(torch.bool)
        self.last_time = torch.full((N,), float("nan"), dtype=torch.float64)
        self.episodes_done = z(torch.long)
        self.static_friction = torch.zeros((N, 3), dtype=torch.float64)
        self.dynamic_friction = torch.zeros((N, 3), dtype=torch.float64)
        self.palm_pos = self.palm_pos0.expand(N, 3).clone()
        self.palm_quat = self.palm_quat0.expand(N, 4).clone()
        self.q_default = self.g_qpos[self.shape_index]
        self.qa = ids.peg_qpos
        #: per environment: the grasp pivot in the peg frame, and where the palm holds it (frame B)
        self.pivot_p = self.g_pivot[self.shape_index].clone()
        self.hold_b = self.g_pos_b[self.shape_index] + quat_rotate_t(self.g_quat_b[self.shape_index], self.pivot_p)

    def lift_offset(self) -> float:
        """The lift's set point (m) that holds the hand at its nominal height against gravity:
        the hand's weight over the servo's stiffness."""
        m = self.model
        return float(m.body_subtreemass[self.ids.palm_body] * abs(m.opt.gravity[2]) / LIFT_KP)

    # ---- reset -----------------------------------------------------------------------------
    def reset_envs(self, ids: torch.Tensor) -> torch.Tensor:
        cfg, n = self.cfg, len(ids)
        r = cfg.randomization
        rnd = cfg.randomize
        U = lambda shape, lo, hi: self.draw(shape, lo, hi) if rnd else torch.full(  # noqa: E731
            shape if isinstance(shape, tuple) else (shape,), 0.5 * (lo + hi), dtype=torch.float64)
        k = self.shape_index[ids]
        b = self.backend
        # hand base pose (per simulation model fields)
        dpos = U((n, 3), -r.hand_pos, r.hand_pos)
        tilt = U((n, 2), -r.hand_tilt, r.hand_tilt)
        palm_quat = quat_mul_t(rpy_quat_t(tilt[:, 0], tilt[:, 1], torch.zeros(n, dtype=torch.float64)),
                               self.palm_quat0.expand(n, 4))
        palm_pos = self.palm_pos0 + dpos
        self.palm_pos[ids], self.palm_quat[ids] = palm_pos, palm_quat
        idn = ids.numpy()
        b.field("body_pos")[idn, self.ids.palm_body] = palm_pos.numpy()
        b.field("body_quat")[idn, self.ids.palm_body] = palm_quat.numpy()
        # peg mass (inertia scaled from the shape's own), frictions
        mass = U(n, *r.peg_mass)
        ipos = torch.tensor(np.stack([self.mass_props[int(j)][1] for j in k]))
        inertia = torch.tensor(np.stack([self.mass_props[int(j)][2] / self.mass_props[int(j)][0] for j in k]))
        b.field("body_mass")[idn, self.ids.peg_body] = mass.numpy()
        b.field("body_ipos")[idn, self.ids.peg_body] = ipos.numpy()
        b.field("body_inertia")[idn, self.ids.peg_body] = (mass[:, None] * inertia).numpy()
        b.set_const(ids)
        mu_s = torch.stack([U(n, *r.peg_friction_static), U(n, *r.hole_friction_static),
                            U(n, *r.hand_friction_static)], -1)
        mu = torch.stack([U(n, *r.peg_friction), U(n, *r.hole_friction), U(n, *r.hand_friction)], -1)
        self.static_friction[ids], self.dynamic_friction[ids] = mu_s, mu
        fr = b.field("geom_friction")
        sub = fr[idn]
        sub[:, self.peg_geoms.numpy(), 0] = 0.01
        sub[:, self.hole_geoms.numpy(), 0] = (0.5 * (mu[:, 0] + mu[:, 1]))[:, None].numpy()
        sub[:, self.hand_geoms.numpy(), 0] = (0.5 * (mu[:, 0] + mu[:, 2]))[:, None].numpy()
        fr[idn] = sub
        # the stored grasp, then the peg's yaw about its axis and tilt about the grasp pivot
        qpos = b.qpos
        qpos[ids.unsqueeze(1), self.qpos_ids.unsqueeze(0)] = self.g_qpos[k]
        pos_b, quat_b, pivot = self.g_pos_b[k], self.g_quat_b[k], self.g_pivot[k].clone()
        if cfg.init == "ood":
            shift = torch.tensor([0.0, 0.0, cfg.ood_shift], dtype=torch.float64)
            pos_b = pos_b + quat_rotate_t(quat_b, shift.expand(n, 3))
            pivot = pivot - shift  # the same point of the hand, lower on the handle
        quat0 = quat_mul_t(palm_quat, quat_b)
        pos0 = palm_pos + quat_rotate_t(palm_quat, pos_b)
        # the sampled yaw is the peg's yaw in the world (0: aligned with the hole), so the yaw
        # the grasp left the peg at is taken out first; the rotation is about the peg's own axis
        yaw = U(n, *r.peg_yaw) - self.g_yaw[k]
        zero = torch.zeros(n, dtype=torch.float64)
        quat1 = quat_mul_t(quat0, rpy_quat_t(zero, zero, yaw))
        tilt = U((n, 2), -r.peg_tilt, r.peg_tilt)
        q_t = rpy_quat_t(tilt[:, 0], tilt[:, 1], zero)
        c = pos0 + quat_rotate_t(quat0, pivot)
        qpos[ids, self.qa:self.qa + 3] = c + quat_rotate_t(q_t, pos0 - c)
        qpos[ids, self.qa + 3:self.qa + 7] = quat_mul_t(q_t, quat1)
        self.reached_once[ids] = False
        self.unheld_steps[ids] = 0
        self.first_reached[ids] = False
        self.success_flag[ids] = False
        self.success_time[ids] = float("nan")
        self.pivot_p[ids] = pivot
        self.hold_b[ids] = pos_b + quat_rotate_t(quat_b, pivot)
        if self.lift is not None:
            b.ctrl[ids, self.lift[1]] = self.lift_offset()
        targets = self.g_targets[k]
        if rnd:
            targets = targets + self.draw((n, 16), -r.hand_dof, r.hand_dof)
        return targets

    def camera(self, env: int = 0):
        """An ``MjvCamera`` that films environment ``env``'s peg and hole from the side (the
        thumb's side, so the fingers do not hide the head)."""
        import mujoco

        cam = mujoco.MjvCamera()
        cam.lookat[:] = (self.hole_pos[env] + torch.tensor([0.0, 0.0, 0.03], dtype=torch.float64)).numpy()
        cam.distance, cam.azimuth, cam.elevation = 0.3, 200.0, -12.0
        return cam

    # ---- state -----------------------------------------------------------------------------
    def peg_pos(self) -> torch.Tensor:
        return self.backend.qpos[:, self.qa:self.qa + 3]

    def peg_quat(self) -> torch.Tensor:
        return self.backend.qpos[:, self.qa + 3:self.qa + 7]

    def peg_yaw(self) -> torch.Tensor:
        """Yaw (rad) of the peg's x axis in the world (0: the head aligned with its hole)."""
        x = quat_rotate_t(self.peg_quat(), torch.tensor([1.0, 0.0, 0.0], dtype=torch.float64).expand(self.num_envs, 3))
        return torch.atan2(x[:, 1], x[:, 0])

    def goal_vector(self) -> torch.Tensor:
        return self.hole_pos - self.peg_pos()

    def goal_reached(self) -> torch.Tensor:
        return goal_reached_at(self.peg_pos(), self.hole_pos, self.cfg.goal_eps, goal_height_limit(self.cfg))

    def held(self) -> torch.Tensor:
        if not hasattr(self, "_tip_modules"):  # the observed tip modules, found once
            self._tip_modules = tip_modules(self.simcop.modules)
        return held_by(self.contact.active[:, self._tip_modules], self.cfg.hold_modules)

    def privileged(self) -> torch.Tensor:
        return torch.cat([self.peg_pos(), self.peg_quat(), self.goal_vector(),
                          self.goal_reached().to(torch.float64).unsqueeze(-1)], -1)

    def yaw_error(self) -> torch.Tensor:
        """``(N,)`` the peg's yaw off the nearest orientation that fits its hole (rad, in
        ``[−P/2, P/2)``, ``P`` the head's symmetry period :data:`~.shapes.SYMMETRY`; 0 for the circle)."""
        period = self.sym_period
        yaw = self.peg_yaw()
        safe = torch.where(period > 0, period, torch.ones_like(period))
        err = torch.remainder(yaw + 0.5 * safe, safe) - 0.5 * safe
        return torch.where(period > 0, err, torch.zeros_like(err))

    def teacher_state(self) -> torch.Tensor:
        """The critic's privileged terms (11), the yaw error to the hole (:meth:`yaw_error`, 1),
        the shape (one-hot, 6) and the peg's linear and angular velocity (world, 6): ``(N, 24)``."""
        v = self.backend.qvel[:, self.ids.peg_dof:self.ids.peg_dof + 6]
        return torch.cat([self.privileged(), self.yaw_error().unsqueeze(-1), self.shape_onehot, v], -1)

    def privileged_layout(self) -> list[str]:
        return (["peg/px", "peg/py", "peg/pz", "peg/qw", "peg/qx", "peg/qy", "peg/qz", "goal/rx", "goal/ry",
                 "goal/rz", "goal/reached"])

    # ---- episode bookkeeping ---------------------------------------------------------------
    def update_episode_state(self) -> None:
        """After physics and contact, before rewards: ``first_reached`` = the goal reached now for
        the first time this episode (while held, with ``goal_needs_hold``); the count of steps
        in a row the peg is not held; the success flag (goal reached while held) and the time of
        the first success."""
        reached = self.goal_reached()
        held = self.held()
        counted = reached & held if self.cfg.goal_needs_hold else reached
        self.first_reached = counted & ~self.reached_once
        self.reached_once |= counted
        self.unheld_steps = torch.where(held, torch.zeros_like(self.unheld_steps), self.unheld_steps + 1)
        success = reached & held
        new = success & ~self.success_flag
        self.success_time[new] = self.episode_length_buf[new].to(torch.float64) * self.control_dt
        self.success_flag |= success

    def success(self) -> torch.Tensor:
        """``(N,)`` bool: the episode has succeeded (goal reached while held), as of the last
        step's :meth:`update_episode_state` (the rsl-rl evaluation protocol reads it at termination)."""
        return self.success_flag.clone()

    def dropped(self) -> torch.Tensor:
        """The peg left the grasp: its grasp pivot is ``drop_distance`` from where the palm holds
        it, it tilted more than ``drop_tilt``, or (``release_s > 0``) it has not been held for
        ``release_s``."""
        out = peg_left_grasp(self.peg_pos(), self.peg_quat(), self.pivot_p, self.palm_pos, self.palm_quat, self.hold_b,
                             self.cfg.drop_distance, self.cfg.drop_tilt)
        if self.cfg.release_s > 0:
            out = out | released(self.unheld_steps, self.control_dt, self.cfg.release_s)
        return out

    def terminated(self) -> torch.Tensor:
        done = self.dropped()
        if self.cfg.terminate_on_success:
            done = done | self.success_flag
        return done

    def episode_metrics(self, ids: torch.Tensor) -> dict[str, float]:
        """Success rate and mean completion time (s) of the episodes of ``ids`` that end now;
        per environment they stay in :attr:`last_success` / :attr:`last_time` (the env resets)."""
        ok = self.success_flag[ids]
        self.last_success[ids] = ok
        self.last_time[ids] = self.success_time[ids]
        self.episodes_done[ids] += 1
        out = {"success": float(ok.double().mean())}
        if bool(ok.any()):
            out["completion_time_s"] = float(self.success_time[ids][ok].mean())
        return out


# ---- the success and failure tests (the task's, and the emulator world's referee's) ----------
def tip_modules(modules) -> list[int]:
    """Indices of the fingertip modules (``*_tip``) in ``modules`` (the sensed modules' order)."""
    return [i for i, m in enumerate(modules) if m.endswith("_tip")]


def goal_reached_at(peg_pos: torch.Tensor, hole_pos: torch.Tensor, eps: float,
                    height_limit: float = math.inf) -> torch.Tensor:
    """``(...,)`` bool: ``‖p_goal − p_peg‖ ≤ eps`` and ``z_peg − z_goal ≤ height_limit`` (world
    frame, m; ``(..., 3)`` each; the second test is off at the default ``inf``)."""
    ok = (hole_pos - peg_pos).norm(dim=-1) <= eps
    if math.isfinite(height_limit):
        ok = ok & (peg_pos[..., 2] - hole_pos[..., 2] <= height_limit)
    return ok


def bore_height_limit(chamfer: float, lead_in: float) -> float:
    """The highest the peg frame's origin (the head's bottom face) may stand above the hole
    floor with the head's full-width section inside the straight bore (m):
    ``HOLE_DEPTH − LEAD_IN_DEPTH·[lead_in > 0] − chamfer`` (15 − 6 − 8 = 1 mm with the default
    chamfer and a lead-in; 7 mm for the plain hole). Below it the head cannot be jammed on the
    funnel: a head turned off its symmetry fits the funnel's mouth but not the bore."""
    top = S.HOLE_DEPTH - (S.LEAD_IN_DEPTH if lead_in > 0 else 0.0)
    return float(top - chamfer)


def goal_height_limit(cfg) -> float:
    """``cfg.goal_in_bore``: :func:`bore_height_limit` of the config's head and hole; else
    ``inf`` (the goal test is the distance ``goal_eps`` alone)."""
    return bore_height_limit(cfg.chamfer, cfg.lead_in) if cfg.goal_in_bore else math.inf


def held_by(tip_active: torch.Tensor, hold_modules: int) -> torch.Tensor:
    """``(...,)`` bool: at least ``hold_modules`` of the fingertip modules are in contact with
    the peg (``tip_active`` ``(..., M_tip)`` bool, the contact sensors' ``active``)."""
    return tip_active.sum(-1) >= hold_modules


def peg_left_grasp(peg_pos, peg_quat, pivot_p, palm_pos, palm_quat, hold_b, drop_distance: float,
                   drop_tilt: float) -> torch.Tensor:
    """``(...,)`` bool: the peg dropped — its grasp pivot (``pivot_p``, peg frame) is more than
    ``drop_distance`` (m) from where the palm holds it (``hold_b``, palm frame; the palm at
    ``palm_pos``/``palm_quat`` in the world), or its axis is tilted more than ``drop_tilt`` (rad)
    from world ``z``. ``peg_pos (..., 3)``, quaternions ``(..., 4)`` w x y z, world frame."""
    q = peg_quat
    c = peg_pos + quat_rotate_t(q / q.norm(dim=-1, keepdim=True), pivot_p)
    held_at = palm_pos + quat_rotate_t(palm_quat, hold_b)
    return ((c - held_at).norm(dim=-1) > drop_distance) | (peg_tilt(q) > drop_tilt)


def released(unheld_steps: torch.Tensor, control_dt: float, release_s: float) -> torch.Tensor:
    """``(...,)`` bool: the peg has not been held for ``release_s`` (s): ``unheld_steps`` control
    steps in a row of ``control_dt`` (s) each."""
    return unheld_steps.to(torch.float64) * control_dt >= release_s - 1e-9


# ---- reward terms (Table 6; the table is InsertionRewards) -----------------------------------
def goal_distance(task: InsertionTask, scale: float) -> torch.Tensor:
    """``exp(−0.5 (d_goal / scale))`` (m), as printed: no square inside the exponential (its
    neighbours have one)."""
    return torch.exp(-0.5 * (task.goal_vector().norm(dim=-1) / scale))


def goal_reached(task: InsertionTask, scale=None) -> torch.Tensor:
    """``1(d_goal ≤ ε)`` on the first step of the episode that reaches it
    (:meth:`InsertionTask.update_episode_state`)."""
    return task.first_reached.to(torch.float64)


def good_contact(task: InsertionTask, scale: float) -> torch.Tensor:
    """``Σ_i 1(‖f_i‖ ≥ scale)`` over the observed modules (true world-frame force, N)."""
    return (task.contact.force_w.norm(dim=-1) >= scale).sum(-1).to(torch.float64)


def rotation_deviation(task: InsertionTask, scale: float) -> torch.Tensor:
    """``1 − exp(−0.5 (θ / scale)²)``, θ the tilt of the peg's axis from world z (rad)."""
    return 1.0 - torch.exp(-0.5 * (peg_tilt(task.peg_quat()) / scale) ** 2)


def hand_pose_deviation(task: InsertionTask, scale: float) -> torch.Tensor:
    """``1 − exp(−0.5 (‖q − q_default‖ / scale)²)``, q_default the stored grasp's angles (rad)."""
    return 1.0 - torch.exp(-0.5 * ((task.joint_pos() - task.q_default).norm(dim=-1) / scale) ** 2)


def yaw_alignment(task: InsertionTask, scale: float) -> torch.Tensor:
    """``exp(−0.5 (e / scale)²)``, ``e`` the yaw off the hole's nearest fitting orientation (rad);
    not in Table 6 (a privileged teacher's shaping term, weight 0 by default)."""
    return torch.exp(-0.5 * (task.yaw_error() / scale) ** 2)


def lost_grasp(task: InsertionTask, scale=None) -> torch.Tensor:
    """``1`` on the step the episode ends because the peg was dropped or released
    (:meth:`InsertionTask.dropped`); not in Table 6 (a teacher's penalty, weight 0 by default:
    under Table 6 a lost peg only forfeits the future reward, and a teacher that let the peg
    slide lost it in 37 % of the trials, docs/results.md)."""
    return task.dropped().to(torch.float64)


#: term name -> function of the task and the row's scale (InsertionTask.reward_functions)
REWARD_FUNCTIONS = {f.__name__: f for f in (goal_distance, goal_reached, good_contact, rotation_deviation,
                                            hand_pose_deviation, yaw_alignment, lost_grasp)}
InsertionTask.reward_functions = REWARD_FUNCTIONS
