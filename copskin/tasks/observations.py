"""Observation assembly: actor and critic vectors of a task, with delays and noise.

Actor (what the policy sees, also on hardware), flat and in this order:

    [ q̃_t (16, rad) | a_{t−1} (16) | contact encoding (D_rep) ]

``q̃`` is the joint angle delayed by ``joint_delay`` (0.05 s) plus joint noise; the contact
encoding (:func:`copskin.tactile.representations.encode`, one of ``base bin mag vec pos taxel
cop``) is computed from the simulated CoP of the observed modules (default: the four
fingertips) delayed per environment by U(``contact_delay``) s, then noised
(:mod:`.noise`). ``taxel`` uses ``cop_to_taxels`` of that CoP (sensor-frame taxel forces).
With ``taxel_mask > 0`` a fraction of the raw taxels is dropped every step and every
representation is recomputed from the masked taxels (``taxels_to_cop``), as on hardware.
With ``round_trip=True`` (and no mask) the CoP goes through the same ``cop_to_taxels`` →
``taxels_to_cop`` round trip with every taxel kept: the estimator's round-trip bias alone,
the unmasked reference for the masked condition (``taxel`` itself is unchanged: its taxels are
``cop_to_taxels`` of the CoP either way). On that taxel path ``cop_method`` picks the estimator
(``"paper"``, default, or ``"refined"``) and ``cop_normal`` the normal the normal-only force is
projected on (``"estimate"``: the estimator's ``n_cop``; ``"surface"``: the sensing surface's
at the estimated point, as the simulator projects and ``copskin deploy`` does by default).

Critic: the actor vector followed by the task's privileged terms (noise- and delay-free).
Teacher (optional, :class:`~.base.Task`): what a privileged teacher sees, delayed like the
actor's touch. All float32; :meth:`ObservationPipeline.tensordict` groups them as ``actor`` /
``critic`` / ``teacher``. A curriculum scales delays and noise by a difficulty level
(:meth:`ObservationPipeline.set_level`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch

from copskin.robot.hand_data import JOINT_NAMES
from copskin.robot.pads import surface_normal_force
from copskin.tactile.cop import CoPResult
from copskin.tactile.multi import MultiCoPModel
from copskin.tactile.representations import REPRESENTATIONS, encode, layout, mask_taxels, obs_dim
from copskin.tactile.xela import allegro_right

from .delay import DelayBuffer, delay_steps
from .noise import NoiseConfig, contact_noise, joint_noise, scaled_noise

__all__ = ["ObsConfig", "ObservationPipeline", "FINGERTIPS", "NUM_JOINTS"]

FINGERTIPS = ("index_tip", "middle_tip", "ring_tip", "thumb_tip")
NUM_JOINTS = 16


@dataclass
class ObsConfig:
    """What the actor observes and how it is corrupted.

    representation: contact encoding name; modules: observed sensor modules; normal_only: keep
    only the surface-normal CoP force (paper default); joint_delay (s); contact_delay (lo, hi) s,
    one value per environment drawn at each reset; taxel_mask: fraction of raw taxels dropped
    per step (0 = off); round_trip: send the CoP through ``cop_to_taxels`` → ``taxels_to_cop``
    with no taxel dropped (what ``taxel_mask > 0`` does, less the mask; implied by a mask);
    cop_method, cop_normal: the estimator and the projection normal of that taxel path (module
    docstring)."""

    representation: str = "cop"
    modules: tuple[str, ...] = FINGERTIPS
    normal_only: bool = True
    noise: NoiseConfig = field(default_factory=NoiseConfig)
    joint_delay: float = 0.05
    contact_delay: tuple[float, float] = (0.05, 0.1)
    taxel_mask: float = 0.0
    round_trip: bool = False
    cop_method: str = "paper"
    cop_normal: str = "estimate"

    def validate(self) -> None:
        if self.representation not in REPRESENTATIONS:
            raise ValueError(f"ObsConfig representation: expected one of {REPRESENTATIONS}, "
                             f"got {self.representation!r}")
        if not self.modules:
            raise ValueError("ObsConfig modules: expected at least one observed module")
        lo, hi = self.contact_delay
        if not (0 <= lo <= hi) or not self.joint_delay >= 0:
            raise ValueError(f"ObsConfig delays: expected 0 <= lo <= hi (s) and joint_delay >= 0, got "
                             f"contact_delay={self.contact_delay}, joint_delay={self.joint_delay}")
        if not 0 <= self.taxel_mask <= 1:
            raise ValueError(f"ObsConfig taxel_mask: expected a fraction in [0, 1], got {self.taxel_mask}")
        if not isinstance(self.round_trip, bool):
            raise ValueError(f"ObsConfig round_trip: expected a bool, got {self.round_trip!r}")
        if self.cop_method not in ("paper", "refined"):
            raise ValueError(f"ObsConfig cop_method: expected 'paper' or 'refined', got {self.cop_method!r}")
        if self.cop_normal not in ("estimate", "surface"):
            raise ValueError(f"ObsConfig cop_normal: expected 'estimate' or 'surface', got {self.cop_normal!r}")
        self.noise.validate()


class ObservationPipeline:
    """Delay buffers, noise and encoding for ``num_envs`` environments.

    Call :meth:`reset` for environments that start an episode and :meth:`push` once per
    control step with the current (true) signals; then :meth:`actor` gives the observation.
    Signals: ``q (N, 16)``; ``force``, ``point`` ``(N, M, 3)`` in sensor frames; ``active (N, M)``.
    """

    def __init__(self, cfg: ObsConfig, num_envs: int, control_dt: float, generator: torch.Generator):
        cfg.validate()

        self.cfg = cfg
        self.num_envs = int(num_envs)
        self.control_dt = float(control_dt)
        self.gen = generator
        arrays = allegro_right()
        missing = [m for m in cfg.modules if m not in arrays]
        if missing:
            raise ValueError(f"ObsConfig modules: unknown module(s) {missing}")
        self.modules = tuple(cfg.modules)
        self.taxel_counts = [arrays[m].num_taxels for m in self.modules]
        self.cop_model = MultiCoPModel([arrays[m] for m in self.modules], method=cfg.cop_method)
        if cfg.cop_normal == "surface":
            from copskin.robot.hand_data import MODULE_PLACEMENTS

            self._kinds = [MODULE_PLACEMENTS[m].kind for m in self.modules]
        M = len(self.modules)
        jd = int(delay_steps(cfg.joint_delay, self.control_dt))
        self.contact_steps = (int(delay_steps(cfg.contact_delay[0], self.control_dt)),
                              int(delay_steps(cfg.contact_delay[1], self.control_dt)))
        self.q_buf = DelayBuffer(self.num_envs, (NUM_JOINTS,), jd)
        self.q_buf.set_delays(torch.full((self.num_envs,), jd))
        cmax = self.contact_steps[1]
        self.f_buf = DelayBuffer(self.num_envs, (M, 3), cmax)
        self.p_buf = DelayBuffer(self.num_envs, (M, 3), cmax)
        self.a_buf = DelayBuffer(self.num_envs, (M,), cmax)
        self.contact_delay_s = torch.zeros(self.num_envs, dtype=torch.float64)
        self._joint_steps = jd
        self.level = 1.0
        self.noise = cfg.noise

    def set_level(self, level: float) -> None:
        """Curriculum difficulty ``level ∈ [0, 1]``: noise magnitudes × level
        (:func:`~.noise.scaled_noise`) from the next step, the joint delay ``round(level · d)``
        steps at once, contact delays ``level · U(lo, hi)`` for episodes that start from now on."""
        level = float(level)
        if not 0.0 <= level <= 1.0:
            raise ValueError(f"ObservationPipeline level: expected a difficulty in [0, 1], got {level}")
        self.level = level
        self.noise = scaled_noise(self.cfg.noise, level)
        self.q_buf.set_delays(torch.full((self.num_envs,), int(round(level * self._joint_steps))))

    # ------------------------------------------------------------------------------------
    @property
    def contact_dim(self) -> int:
        return obs_dim(self.cfg.representation, self.taxel_counts)

    @property
    def actor_dim(self) -> int:
        return 2 * NUM_JOINTS + self.contact_dim

    def actor_layout(self) -> list[str]:
        return ([f"q/{j}" for j in JOINT_NAMES] + [f"prev_action/{j}" for j in JOINT_NAMES]
                + layout(self.cfg.representation, self.modules, self.taxel_counts))

    def reset(self, ids: torch.Tensor, q: torch.Tensor, force: torch.Tensor, point: torch.Tensor,
              active: torch.Tensor) -> None:
        """Start episodes in ``ids``: draw contact delays, fill the histories with the given
        signals (rows for ``ids`` only)."""
        if len(ids) == 0:
            return
        lo, hi = self.cfg.contact_delay
        d = self.level * (lo + (hi - lo) * torch.rand(len(ids), generator=self.gen, dtype=torch.float64))
        self.contact_delay_s[ids] = d
        steps = delay_steps(d, self.control_dt)
        for b in (self.f_buf, self.p_buf, self.a_buf):
            b.set_delays(steps, ids)
        self.q_buf.reset(ids, q)
        self.f_buf.reset(ids, force)
        self.p_buf.reset(ids, point)
        self.a_buf.reset(ids, active.to(torch.float64))

    def push(self, q: torch.Tensor, force: torch.Tensor, point: torch.Tensor, active: torch.Tensor) -> None:
        self.q_buf.push(q)
        self.f_buf.push(force)
        self.p_buf.push(point)
        self.a_buf.push(active.to(torch.float64))

    def contact_encoding(self) -> torch.Tensor:
        """The delayed, noisy contact encoding ``(N, D_rep)`` (float64)."""
        rep = self.cfg.representation
        if rep == "base":
            return torch.zeros((self.num_envs, 0), dtype=torch.float64)
        active = self.a_buf.get() > 0.5
        force, point = contact_noise(self.f_buf.get(), self.p_buf.get(), active, self.noise, self.gen)
        taxels = None
        through = self.cfg.round_trip or self.cfg.taxel_mask > 0  # CoP -> taxels -> CoP
        if rep == "taxel" or through:
            taxels = self.cop_model.cop_to_taxels(force, point)
        if self.cfg.taxel_mask > 0:
            taxels = [mask_taxels(t, self.cfg.taxel_mask, self.gen)[0] for t in taxels]
        if through and rep != "taxel":
            cop = self.cop_model.taxels_to_cop(taxels)
            force, point, active = cop.force, cop.point, cop.active
            if self.cfg.normal_only:
                force = (cop.normal_force() if self.cfg.cop_normal == "estimate"
                         else surface_normal_force(cop.force, cop.point, self._kinds))
            force = torch.where(active.unsqueeze(-1), force, 0.0)
            point = torch.where(active.unsqueeze(-1), point, 0.0)
        if rep == "taxel":
            return encode("taxel", taxel_forces=taxels)
        cop = CoPResult(force=force, point=point, normal=torch.zeros_like(force), active=active)
        return encode(rep, cop)

    def actor(self, prev_action: torch.Tensor) -> torch.Tensor:
        """The actor observation ``(N, actor_dim)`` float32."""
        q = joint_noise(self.q_buf.get(), self.noise, self.gen)
        return torch.cat([q, prev_action.to(torch.float64), self.contact_encoding()], -1).to(torch.float32)

    @staticmethod
    def tensordict(actor: torch.Tensor, privileged: torch.Tensor, teacher: torch.Tensor | None = None):
        """``TensorDict(actor=actor, critic=[actor | privileged][, teacher=teacher])`` with batch
        size ``(N,)``."""
        from tensordict import TensorDict

        critic = torch.cat([actor, privileged.to(torch.float32)], -1)
        groups = {"actor": actor, "critic": critic}
        if teacher is not None:
            groups["teacher"] = teacher.to(torch.float32)
        return TensorDict(groups, batch_size=[actor.shape[0]])
