"""The batched task: the rsl-rl 5.x VecEnv contract over a physics backend.

A task subclasses :class:`Task` and implements six small hooks (everything else — the action
pipeline, PD-gain randomization, contact sensing, observation delays and noise, rewards as
named weighted terms, auto-reset, divergence handling, logging — lives here):

=========================  ==================================================================
``build_scene()``          the ``MjSpec`` (use :meth:`Task.hand_spec` for the hand, add objects)
``setup()``                optional: look up ids in ``self.model`` after compilation
``reset_envs(ids)``        after the backend reset ``ids`` to model defaults: write their state
                           (``self.backend.qpos[ids]`` ...), randomize their model fields, and
                           return their initial joint targets ``(len(ids), 16)`` (rad)
``privileged()``           the critic's privileged terms ``(N, P)`` (true state, no noise)
``reward_terms()``         a list of :class:`RewardTerm` (name, signed weight, value ``(N,)``);
                           the default reads the config's reward table (below)
``terminated()``           ``(N,)`` bool: the episode ends for a task reason (not time)
=========================  ==================================================================

Reward table (mjlab / IsaacLab style): a task declares ``cfg.rewards`` (a dataclass of
:class:`~copskin.tasks.config.RewardTermCfg` rows: signed weight, kernel scale) and the class
attribute ``reward_functions`` (term name → ``f(task, scale) -> (N,)``, a small function that
reads the state and changes nothing); the default :meth:`Task.reward_terms` evaluates every
row in the table's order. Episode bookkeeping that rewards or terminations read (first-reach
flags, success times) lives in ``update_episode_state()``, which :meth:`Task.step` calls after
the physics and contact and before the rewards.

and may override ``update_episode_state()`` (above), ``teacher_state()`` (the true state a
privileged teacher sees, default ``privileged()``), ``episode_metrics(ids)`` (extra numbers logged when episodes of ``ids``
end, e.g. time-to-fall or success), ``privileged_layout()`` and ``post_settle(ids)`` (runs
after the optional reset settle, ``cfg.reset_settle_s``: the new state first runs that long
with its targets held, so objects come to rest before the episode starts; each settle costs
physics time for the reset environments).

Step (one control period ``timestep × substeps``):

1. ``q*, Δ = apply_actions(a_t, q*, Δ)`` (:mod:`.actions`), ``ctrl ← q*``;
2. physics: ``substeps`` substeps, forward stages at the new state; diverged simulations
   (NaN, exploding velocity, MuJoCo's bad-state warnings) are flagged, not raised;
3. contact of the sensed modules (``self.contact``: :class:`~copskin.sim.contact.SimContact`
   as torch tensors), then ``update_episode_state()``;
4. ``r = Σ_k w_k · term_k`` (× control period if ``cfg.reward_dt``; 0 for diverged envs);
5. ``dones = terminated | time_out | diverged``; ``extras["time_outs"]`` = truncation only;
   ``extras["log"]`` holds every weighted term's mean (``/reward/<name>``), finished
   episodes' summaries and the divergence count;
6. finished environments reset (only those: others are not touched), observation buffers
   advance, the new observation is assembled.

Teacher observation (``obs["teacher"]``, for a privileged teacher that a touch student can
imitate): ``[q*_t (16) | a_{t−1} (16) | s_{t−d}]`` — the current joint targets and the previous
action (both known to the robot without delay) and ``teacher_state()`` delayed by each
environment's contact delay ``d`` (the actor's touch delay), noise-free.

Curriculum (:meth:`Task.set_difficulty`): a level ``s ∈ [0, 1]`` scales the observation delays
and noise (:meth:`~.observations.ObservationPipeline.set_level`) and every randomization range
drawn with :meth:`Task.draw` about its midpoint; 1 (the default) is the full task.

Everything is on the CPU (``device = "cpu"``); observations and rewards are float32. The
physics backend is ``cfg.backend``: ``"batch"`` (``mujoco.batch``, float64) or ``"warp"``
(MuJoCo Warp on a GPU, float32, seen through :class:`~copskin.sim.mirror.HostMirror` as CPU
float64 tensors: one state/output copy each way per control step).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import torch

from copskin.robot import allegro
from copskin.robot.dynamics import apply_to_batch, joint_dof_ids
from copskin.robot.hand_data import JOINT_NAMES
from copskin.sim.backend import make_backend
from copskin.sim.contact import SimCoP
from copskin.sysid.actuators import dynamics_for_gains

from .actions import apply_actions
from .config import TaskConfig, reward_rows
from .delay import DelayBuffer
from .observations import NUM_JOINTS, ObservationPipeline

__all__ = ["Task", "RewardTerm", "ContactState"]


@dataclass
class RewardTerm:
    """One reward term: ``weight · value`` is added to the reward. Penalties carry a negative
    weight (the paper's table prints penalty weights as magnitudes)."""

    name: str
    weight: float
    value: torch.Tensor


@dataclass
class ContactState:
    """Per-module contact of the sensed modules, torch float64, sensor frames:
    ``force``/``point`` ``(N, M, 3)``, ``active`` ``(N, M)``, ``force_w`` world frame."""

    force: torch.Tensor
    point: torch.Tensor
    active: torch.Tensor
    force_w: torch.Tensor


class Task:
    """Base of the batched tasks (module docstring). ``Task(cfg)`` builds, compiles and resets."""

    name: ClassVar[str] = "task"
    Config: ClassVar[type[TaskConfig]] = TaskConfig
    #: output fields the task reads besides those the base binds
    outputs: ClassVar[tuple[str, ...]] = ()
    #: reward term name -> ``f(task, scale) -> (N,)``: the functions of ``cfg.rewards``' rows
    reward_functions: ClassVar[dict] = {}

    def __init__(self, cfg: TaskConfig):
        cfg.validate()
        if cfg.rewards is not None:
            rows = {name for name, _ in reward_rows(cfg.rewards)}
            if rows != set(self.reward_functions):
                raise ValueError(f"{type(self).__name__} rewards: the table's terms {sorted(rows)} and the "
                                 f"task's reward functions {sorted(self.reward_functions)} differ")
        self.cfg = cfg
        self.num_envs = int(cfg.num_envs)
        self.num_actions = NUM_JOINTS
        self.device = "cpu"
        self.control_dt = cfg.control_dt
        self.max_episode_length = int(math.ceil(cfg.episode_s / self.control_dt - 1e-9))
        self.episode_length_buf = torch.zeros(self.num_envs, dtype=torch.long)
        self.gen = torch.Generator().manual_seed(int(cfg.seed))

        # the identified actuator model for these gains when an actuators.yaml exists
        self.dynamics, self.actuator_source = dynamics_for_gains(cfg.kp, cfg.kv, paths=cfg.actuators)
        nominal = self.dynamics.per_joint()
        self.spec = self.build_scene()
        self.model = allegro.compile_model(self.spec)
        outs = ("sensordata", "site_xpos", "site_xmat", "xpos", "xquat") + tuple(self.outputs)
        self.backend = make_backend(cfg.backend, self.model, self.num_envs, nthread=cfg.nthread,
                                    outputs=tuple(dict.fromkeys(outs)), max_qvel=cfg.max_qvel,
                                    device=cfg.warp_device or None, nconmax=cfg.warp_nconmax or None,
                                    njmax=cfg.warp_njmax or None)
        self.simcop = SimCoP(self.model, modules=cfg.observation.modules, normal_only=cfg.observation.normal_only)
        act, dof = joint_dof_ids(self.model)
        import mujoco

        jnt = np.array([mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in JOINT_NAMES])
        self.act_ids = torch.from_numpy(act)
        self.dof_ids = torch.from_numpy(dof)
        self.qpos_ids = torch.from_numpy(self.model.jnt_qposadr[jnt].astype(np.int64))
        rng = torch.from_numpy(self.model.jnt_range[jnt].copy())
        self.q_lower, self.q_upper = rng[:, 0], rng[:, 1]

        N = self.num_envs
        z = lambda: torch.zeros((N, NUM_JOINTS), dtype=torch.float64)  # noqa: E731
        self.targets, self.increment, self.actions, self.prev_actions = z(), z(), z(), z()
        self.kp_nominal = torch.as_tensor(nominal["kp"], dtype=torch.float64)
        self.kv_nominal = torch.as_tensor(nominal["kv"], dtype=torch.float64)
        self.kp = self.kp_nominal.expand(N, NUM_JOINTS).clone()
        self.kv = self.kv_nominal.expand(N, NUM_JOINTS).clone()
        self.obs_pipe = ObservationPipeline(cfg.observation, N, self.control_dt, self.gen)
        self.diverged_total = 0
        self.difficulty = 1.0
        self._episode_sums: dict[str, torch.Tensor] = {}
        self.setup()
        self._teacher_buf = None  # sized at the first reset, from teacher_state()
        self._reset_idx(torch.arange(N))
        self._push_observations()
        self._obs = self._observe()

    # ---- hooks ---------------------------------------------------------------------------
    def build_scene(self):
        raise NotImplementedError

    def setup(self) -> None:
        pass

    def reset_envs(self, ids: torch.Tensor) -> torch.Tensor:
        raise NotImplementedError

    def post_settle(self, ids: torch.Tensor) -> None:
        """Optional: the last word on the reset state of ``ids``, after the settle phase if
        ``cfg.reset_settle_s > 0`` (e.g. place an object on what has settled); a forward
        pass follows."""

    def privileged(self) -> torch.Tensor:
        raise NotImplementedError

    def privileged_layout(self) -> list[str]:
        return [f"privileged/{i}" for i in range(self.privileged().shape[-1])]

    def teacher_state(self) -> torch.Tensor:
        """The true state ``(N, S)`` a privileged teacher sees (delayed like the touch)."""
        return self.privileged()

    def update_episode_state(self) -> None:
        """Optional: update per-episode bookkeeping from the new state (after physics and
        contact, before rewards and terminations; module docstring)."""

    def reward_terms(self) -> list[RewardTerm]:
        """The rows of ``cfg.rewards`` evaluated by :attr:`reward_functions`: ``[RewardTerm(name,
        row.weight, f_name(self, row.scale)), ...]`` in the table's order (reads state only)."""
        if self.cfg.rewards is None:
            raise NotImplementedError(f"{type(self).__name__}: no reward table (cfg.rewards) and no reward_terms()")
        return [RewardTerm(name, row.weight, self.reward_functions[name](self, row.scale))
                for name, row in reward_rows(self.cfg.rewards)]

    def terminated(self) -> torch.Tensor:
        raise NotImplementedError

    def episode_metrics(self, ids: torch.Tensor) -> dict[str, float]:
        return {}

    # ---- helpers for tasks ---------------------------------------------------------------
    def hand_spec(self, **hand_overrides):
        """The hand as an ``MjSpec`` with the task's timestep, actuator model (identified for its
        gains when an ``actuators.yaml`` exists, else nominal) and sensors on the observed modules; ``hand_overrides`` go to :class:`~copskin.robot.allegro.HandConfig`."""
        kw = dict(timestep=self.cfg.timestep, dynamics=self.dynamics, modules=tuple(self.cfg.observation.modules))
        kw.update(hand_overrides)
        return allegro.build(allegro.HandConfig(**kw))

    def joint_pos(self) -> torch.Tensor:
        """Hand joint angles ``(N, 16)`` (rad), hardware order."""
        return self.backend.qpos[:, self.qpos_ids]

    def joint_vel(self) -> torch.Tensor:
        return self.backend.qvel[:, self.dof_ids]

    def uniform(self, shape, lo: float, hi: float) -> torch.Tensor:
        """``U(lo, hi)`` float64 samples from the task's generator."""
        return lo + (hi - lo) * torch.rand(shape, generator=self.gen, dtype=torch.float64)

    def draw(self, shape, lo: float, hi: float) -> torch.Tensor:
        """A randomization draw under the curriculum: ``m + s · (U(lo, hi) − m)``, ``m`` the
        midpoint and ``s`` :attr:`difficulty` (``s = 1``: ``U(lo, hi)``; ``s = 0``: ``m``)."""
        u = self.uniform(shape, lo, hi)
        if self.difficulty == 1.0:
            return u
        m = 0.5 * (lo + hi)
        return m + self.difficulty * (u - m)

    def set_difficulty(self, level: float) -> None:
        """Curriculum level ``s ∈ [0, 1]`` (module docstring); noise from the next step,
        randomization and contact delays for episodes that start from now on."""
        level = float(level)
        if not 0.0 <= level <= 1.0:
            raise ValueError(f"{type(self).__name__}.set_difficulty level: expected a value in [0, 1], got {level}")
        self.difficulty = level
        self.obs_pipe.set_level(level)

    # ---- the VecEnv contract ---------------------------------------------------------------
    def get_observations(self):
        """``TensorDict(actor=(N, D_a), critic=(N, D_a + P))`` of the current step."""
        return self._obs

    def reset(self):
        """Reset every environment; returns ``(observations, extras)``."""
        self._reset_idx(torch.arange(self.num_envs))
        self._push_observations()
        self._obs = self._observe()
        return self._obs, {}

    def step(self, actions: torch.Tensor):
        """One control step (module docstring): ``(obs, rewards (N,), dones (N,), extras)``."""
        a = torch.as_tensor(actions).detach().to(device="cpu", dtype=torch.float64)
        if a.shape != (self.num_envs, NUM_JOINTS):
            raise ValueError(f"{type(self).__name__}.step actions: expected shape ({self.num_envs}, {NUM_JOINTS}), "
                             f"got {tuple(a.shape)}")
        self.targets, self.increment = apply_actions(a, self.targets, self.increment, self.q_lower, self.q_upper,
                                                     self.cfg.action.scale, self.cfg.action.alpha)
        self.prev_actions = self.actions
        self.actions = a.clamp(-1.0, 1.0)
        self.backend.ctrl[:, self.act_ids] = self.targets
        diverged = self.backend.step(self.cfg.substeps).clone()
        self.episode_length_buf += 1
        self._refresh_contact()
        self.update_episode_state()

        terms = self.reward_terms()
        reward = torch.zeros(self.num_envs, dtype=torch.float64)
        log: dict[str, float] = {}
        scale = self.control_dt if self.cfg.reward_dt else 1.0
        for t in terms:
            v = t.weight * scale * t.value.to(torch.float64)
            reward += v
            log[f"/reward/{t.name}"] = float(v[~diverged].mean()) if bool((~diverged).any()) else 0.0
        diverged |= ~torch.isfinite(reward)
        reward = torch.where(diverged, 0.0, reward)
        for t in terms:
            s = self._episode_sums.setdefault(t.name, torch.zeros(self.num_envs, dtype=torch.float64))
            s += torch.where(diverged, 0.0, t.weight * scale * t.value.to(torch.float64))
        terminated = self.terminated() | diverged
        time_outs = (self.episode_length_buf >= self.max_episode_length) & ~terminated
        dones = terminated | time_outs
        n_div = int(diverged.sum())
        self.diverged_total += n_div
        log["/diverged"] = float(n_div)
        log["/diverged_total"] = float(self.diverged_total)
        ids = dones.nonzero().flatten()
        if len(ids):
            log["/episode/length_s"] = float(self.episode_length_buf[ids].double().mean()) * self.control_dt
            for name, s in self._episode_sums.items():
                log[f"/episode/{name}"] = float(s[ids].mean())
            for k, v in self.episode_metrics(ids).items():
                log[f"/episode/{k}"] = float(v)
            self._reset_idx(ids)
        self._push_observations()
        self._obs = self._observe()
        extras = {"time_outs": time_outs, "log": log, "diverged": diverged, "terminated": terminated}
        return self._obs, reward.to(torch.float32), dones.to(torch.long), extras

    # ---- internals -----------------------------------------------------------------------
    def _refresh_contact(self) -> None:
        b = self.backend
        c = self.simcop(b.read("sensordata").numpy(), b.read("site_xpos").numpy(), b.read("site_xmat").numpy())
        self.contact = ContactState(force=torch.from_numpy(c.force), point=torch.from_numpy(c.point),
                                    active=torch.from_numpy(c.active), force_w=torch.from_numpy(c.force_w))

    def _reset_idx(self, ids: torch.Tensor) -> None:
        ids = ids.to(torch.long)
        if len(ids) == 0:
            return
        self.backend.reset(ids)
        q0 = self.reset_envs(ids).to(torch.float64)
        if q0.shape != (len(ids), NUM_JOINTS):
            raise ValueError(f"{type(self).__name__}.reset_envs: expected initial targets ({len(ids)}, {NUM_JOINTS}), "
                             f"got {tuple(q0.shape)}")
        q0 = torch.minimum(torch.maximum(q0, self.q_lower), self.q_upper)
        self.targets[ids] = q0
        self.increment[ids] = 0.0
        self.actions[ids] = 0.0
        self.prev_actions[ids] = 0.0
        ctrl = self.backend.ctrl
        ctrl[ids.unsqueeze(1), self.act_ids.unsqueeze(0)] = q0
        if self.cfg.randomize:
            n = len(ids)
            # one factor per joint and episode (Table 7: P ×U(0.8, 1.2), D ×U(0.7, 1.3))
            r = self.cfg.randomization
            self.kp[ids] = self.kp_nominal * self.draw((n, NUM_JOINTS), *r.kp_scale)
            self.kv[ids] = self.kv_nominal * self.draw((n, NUM_JOINTS), *r.kv_scale)
            apply_to_batch(self.backend.batch, self.model, kp=self.kp.numpy(), kv=self.kv.numpy())
        settle = int(round(self.cfg.reset_settle_s / self.cfg.timestep))
        if settle > 0:  # let the reset state come to rest (targets held) before the episode starts
            self.backend.forward(ids)
            # (a simulation that diverges here is flagged by the next step and reset again)
            self.backend.step(settle, ids=ids)
        self.post_settle(ids)
        self.backend.forward(ids)
        self.episode_length_buf[ids] = 0
        for s in self._episode_sums.values():
            s[ids] = 0.0
        self._refresh_contact()
        c = self.contact
        self.obs_pipe.reset(ids, self.joint_pos()[ids], c.force[ids], c.point[ids], c.active[ids])
        state = self.teacher_state()
        if self._teacher_buf is None:
            self._teacher_buf = DelayBuffer(self.num_envs, (state.shape[-1],), self.obs_pipe.f_buf.length - 1)
        self._teacher_buf.set_delays(self.obs_pipe.f_buf.delays[ids], ids)
        self._teacher_buf.reset(ids, state[ids])

    def _push_observations(self) -> None:
        c = self.contact
        self.obs_pipe.push(self.joint_pos(), c.force, c.point, c.active)
        self._teacher_buf.push(self.teacher_state())

    def _observe(self):
        actor = self.obs_pipe.actor(self.actions)
        teacher = torch.cat([self.targets, self.actions, self._teacher_buf.get()], -1)
        return self.obs_pipe.tensordict(actor, self.privileged(), teacher)

    @property
    def obs_dims(self) -> dict[str, int]:
        return {k: int(v.shape[-1]) for k, v in self._obs.items()}

    def render_data(self, i: int = 0):
        """``(model_i, data_i)`` of environment ``i`` for rendering."""
        return self.backend.get_data(i)
