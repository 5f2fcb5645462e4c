"""The task-specific parts of the emulator world's evaluation (:mod:`.world_eval`).

The evaluation itself — the simulator's trial batch, the world per trial, the XELA server and
client, the tare, the deploy loop, the summary and the side-by-side tables — is one code path
for every task. What differs per task is a :class:`WorldTask`:

* which protocol conditions the world runs (:meth:`WorldTask.conditions`; balancing: every
  evaluation ball; insertion: the nominal, OOD-init and masked groups, one condition per shape)
  and the CLI option that selects among them (``--ball`` / ``--shape``, with ``--group``);
* the referee (:meth:`WorldTask.referee`): the task's own termination tests applied to the
  world's simulation at every control boundary, never seen by the policy;
* the trial record (:meth:`WorldTask.record`): the per-trial keys the task's protocol metric
  (:func:`copskin.rl.protocol.summarize`) reads, exactly as the simulator's rollout writes them;
* the table cell of a summary row (:meth:`WorldTask.cell`) and the ratio emulator / simulator.

Every world starts from the simulator trial's own model and state (``task.render_data(j)``, after
the reset and its settle), with the servos holding the trial's initial targets
(``task.targets[j]``: the balance support pose, the insertion grasp with its Table 7 DOF noise)
and the nominal actuator model for the task's gains (:func:`task_world`). The world's skin reads
the same ``contact/<module>`` sensors the task's observation reads: the balance scene's pads
sense only the plate (``sense="plate"``), the insertion scene's only the peg (``sense="peg"``).

Referees are called as ``referee(data, t)`` with ``t`` the world's time (s, a control boundary
``k · dt``, ``k ≥ 1``, each once and in order); ``True`` ends the trial.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from copskin.robot.dynamics import HandDynamics

from .world import EmulatedWorld

__all__ = ["WorldTask", "BalanceWorld", "taxel_mask_of", "InsertionWorld", "FallReferee", "InsertionReferee", "WORLD_TASKS",
           "world_task", "task_world"]


def taxel_mask_of(overrides: dict) -> float:
    """The fraction of taxel readings a condition's task ``overrides`` drop (``taxel_mask``)."""
    return float(overrides.get("taxel_mask", overrides.get("observation.taxel_mask", 0.0)) or 0.0)


def task_world(task, j: int, world_cfg, modules, trial: int, referee=None) -> EmulatedWorld:
    """The :class:`~.world.EmulatedWorld` of environment ``j`` of ``task`` (its model and state,
    its initial targets ``(16,)``), the gap ``world_cfg``, the sensed ``modules`` and the referee
    ``referee(model)`` makes on the world's model (e.g. ``lambda m: wt.referee(task, j, m)``).

    The world's hand is the nominal hand for the task's gains whatever ``actuators.yaml`` the
    simulator uses (an identified file aligns the simulator to the hand, not the hand to it)."""
    model, data = task.render_data(j)
    nominal = {k: v for k, v in HandDynamics(kp=task.cfg.kp, kv=task.cfg.kv).per_joint().items()
               if k in ("kp", "kv", "damping", "frictionloss")}
    return EmulatedWorld(model, data, world_cfg, modules, task.targets[j].numpy(), nominal=nominal, trial=trial,
                         referee=None if referee is None else referee(model))


class _Boundaries:
    """Checks that a referee is called at the control boundaries ``k · dt`` (k = 1, 2, ...), once
    each and in order (a stateful test such as insertion's release counter needs every one)."""

    def __init__(self, dt: float):
        if not (isinstance(dt, (int, float)) and dt > 0):
            raise ValueError(f"dt: expected a positive control period (s), got {dt!r}")
        self.dt, self.k = float(dt), 0

    def next(self, t: float) -> int:
        k = int(round(t / self.dt))
        if abs(k * self.dt - t) > 1e-6 or k != self.k + 1:
            raise RuntimeError(f"referee: called at t = {t:.6f} s; expected the next control boundary "
                               f"{(self.k + 1) * self.dt:.6f} s (k = {self.k + 1}, dt = {self.dt:g} s)")
        self.k = k
        return k


class FallReferee:
    """Balancing's fall test (:class:`copskin.tasks.balance.BalanceTask`): the ball's centre
    (``qpos[ball_z]``, world ``z``, m) below ``z_min`` (the plate's default top minus the ball's
    radius). Stateless."""

    def __init__(self, ball_z: int, z_min: float):
        self.ball_z, self.z_min = int(ball_z), float(z_min)

    def __call__(self, data, t: float) -> bool:
        return bool(data.qpos[self.ball_z] < self.z_min)


class InsertionReferee:
    """Insertion's success and failure tests (:class:`copskin.tasks.insertion.InsertionTask`'s
    ``update_episode_state``, ``success``, ``dropped`` — the same functions) on one world.

    At each control boundary ``t = k · dt``, from the world's state: goal reached
    (:func:`~copskin.tasks.insertion.goal_reached_at`, the peg frame's origin within ``goal_eps``
    of the hole floor's centre, and with ``goal_in_bore`` at most ``bore_height_limit`` above it), held (:func:`~copskin.tasks.insertion.held_by`: ≥ ``hold_modules``
    fingertip contact sensors active on the peg), the count of boundaries in a row not held;
    success = reached and held (the first such ``t`` is :attr:`success_time`); failure = dropped or
    tilted (:func:`~copskin.tasks.insertion.peg_left_grasp`) or released
    (:func:`~copskin.tasks.insertion.released`). Either ends the trial (``terminate_on_success``).

    Args:
        model: the world's ``MjModel`` (its ``contact/<module>`` sensors and ``module/`` sites).
        modules: the task's sensed modules (``task.simcop.modules``; the tips among them count).
        cfg: the task's :class:`~copskin.tasks.insertion.InsertionConfig`.
        dt: the control period (s).
        peg_q: the peg's free joint ``qpos`` address (position 3, then quaternion w x y z).
        hole_pos: ``(3,)`` the goal ``p_goal`` (world, m); ``pivot_p`` ``(3,)`` the grasp pivot
            in the peg frame; ``palm_pos`` ``(3,)`` / ``palm_quat`` ``(4,)`` the palm's pose (world);
            ``hold_b`` ``(3,)`` where the palm holds the pivot (palm frame).
    """

    def __init__(self, model, modules, cfg, dt: float, peg_q: int, hole_pos, pivot_p, palm_pos, palm_quat, hold_b):
        from copskin.sim.contact import SimCoP
        from copskin.tasks.insertion import tip_modules

        self.cfg, self.peg_q = cfg, int(peg_q)
        self.reader = SimCoP(model, modules=modules, normal_only=cfg.observation.normal_only)
        self.tips = tip_modules(self.reader.modules)
        if len(self.tips) < cfg.hold_modules:
            raise ValueError(f"modules: {list(modules)} hold {len(self.tips)} fingertip modules; the hold test "
                             f"needs at least hold_modules = {cfg.hold_modules}")
        as_t = lambda x, n: torch.as_tensor(np.asarray(x, dtype=np.float64).reshape(n))  # noqa: E731
        self.hole_pos, self.pivot_p, self.hold_b = as_t(hole_pos, 3), as_t(pivot_p, 3), as_t(hold_b, 3)
        self.palm_pos, self.palm_quat = as_t(palm_pos, 3), as_t(palm_quat, 4)
        self.clock = _Boundaries(dt)
        self.unheld_steps = torch.tensor(0)
        self.success = False
        self.success_time: float | None = None
        self.failure = ""  # "dropped" | "released" once failed

    @classmethod
    def of_task(cls, task, j: int, model) -> "InsertionReferee":
        """The referee of environment ``j`` of an :class:`~copskin.tasks.insertion.InsertionTask`
        (its goal, grasp pivot, palm pose and hold point as reset drew them), on ``model``."""
        return cls(model, task.simcop.modules, task.cfg, task.control_dt, task.qa, task.hole_pos[j], task.pivot_p[j],
                   task.palm_pos[j], task.palm_quat[j], task.hold_b[j])

    def tests(self, data) -> dict:
        """The state tests of ``data`` now (no bookkeeping): ``reached``, ``held``, ``left_grasp``."""
        from copskin.tasks.insertion import goal_height_limit, goal_reached_at, held_by, peg_left_grasp

        qp = torch.from_numpy(np.array(data.qpos[self.peg_q:self.peg_q + 7], dtype=np.float64))
        pos, quat = qp[:3], qp[3:]
        c = self.reader.from_data(data)
        return {"reached": bool(goal_reached_at(pos, self.hole_pos, self.cfg.goal_eps,
                                                         goal_height_limit(self.cfg))),
                "held": bool(held_by(torch.from_numpy(c.active[self.tips]), self.cfg.hold_modules)),
                "left_grasp": bool(peg_left_grasp(pos, quat, self.pivot_p, self.palm_pos, self.palm_quat, self.hold_b,
                                                  self.cfg.drop_distance, self.cfg.drop_tilt))}

    def __call__(self, data, t: float) -> bool:
        from copskin.tasks.insertion import released

        k = self.clock.next(t)
        s = self.tests(data)
        self.unheld_steps = torch.tensor(0) if s["held"] else self.unheld_steps + 1
        if s["reached"] and s["held"] and not self.success:
            self.success, self.success_time = True, k * self.clock.dt
        rel = self.cfg.release_s > 0 and bool(released(self.unheld_steps, self.clock.dt, self.cfg.release_s))
        if not self.failure and (s["left_grasp"] or rel):
            self.failure = "dropped" if s["left_grasp"] else "released"
        return bool(self.failure) or (self.success and self.cfg.terminate_on_success)


class WorldTask:
    """A task's parts of the world evaluation (module docstring). Subclasses set :attr:`name`,
    :attr:`option` (the CLI option naming conditions) and :attr:`keys` (per-trial record keys)."""

    name = ""
    option = ""
    keys: tuple[str, ...] = ("time_s", "terminated", "time_out", "diverged", "steps")

    #: the protocol groups the world runs (``None``: all)
    groups: tuple[str, ...] | None = None

    def conditions(self, proto, observation: str = "deploy") -> list:
        """The protocol conditions (:class:`~copskin.rl.protocol.Condition`) the world runs with
        the ``observation`` (``"oracle"`` reads no taxels: no condition that masks them)."""
        return [c for c in proto.conditions if (self.groups is None or c.group in self.groups)
                and (observation != "oracle" or taxel_mask_of(c.overrides) == 0)]

    def referee(self, task, j: int, model):
        raise NotImplementedError

    def record(self, world: EmulatedWorld, steps: int, dt: float) -> dict:
        """The trial's outcome after at most ``steps`` ticks of ``dt`` (s): ``time_s`` (the end:
        the referee's first ``True``, else the cap ``steps · dt``), ``terminated``, ``time_out``,
        ``diverged``, ``steps``."""
        ended = world.ended_at is not None
        t = float(world.ended_at) if ended else steps * dt
        return {"time_s": t, "terminated": ended, "time_out": not ended, "diverged": False,
                "steps": int(round(t / dt))}

    def cell(self, row: dict | None) -> str:
        raise NotImplementedError

    def score(self, row: dict) -> float:
        """The row's headline number, the one whose emulator / simulator ratio is tabled."""
        raise NotImplementedError

    def describe(self, rec: dict) -> str:
        """One trial's outcome in words (progress lines)."""
        return f"{'ended at' if rec['terminated'] else 'held'} {rec['time_s']:.2f} s"

    def default_out(self, policy_dir):
        """Where the results go without ``--out``."""
        from copskin.rl.evaluate import results_dir

        return results_dir(policy_dir)


class BalanceWorld(WorldTask):
    """Ball balancing: every evaluation ball; time-to-fall (the first boundary at which the ball
    fell, else the cap)."""

    name, option = "balance", "--ball"

    def referee(self, task, j, model):
        return FallReferee(int(task.ball_q) + 2, float(task.plate_top0 - task.ball_spec.radius))

    def cell(self, row):
        if row is None:
            return "–"
        return f"{row['time_to_fall_mean']:.2f} ± {row['time_to_fall_std']:.2f} (n={row['trials']})"

    def score(self, row):
        return row["time_to_fall_mean"]

    def describe(self, rec):
        return f"{'fell at' if rec['terminated'] else 'held'} {rec['time_s']:.2f} s"

    def default_out(self, policy_dir):
        # the balance world's results have always gone next to the shipped simulator results
        # (docs/world.md, experiments/world_balance.sh read them there)
        from pathlib import Path

        return Path(policy_dir) / "eval"


class InsertionWorld(WorldTask):
    """Peg-in-hole insertion: the protocol's nominal, OOD-init and masked groups (one condition per
    shape each; the masked group's taxels are dropped by the deploy observation); success
    (goal reached while held) and its completion time, failure (dropped, tilted, released)."""

    name, option = "insertion", "--shape"
    keys = WorldTask.keys + ("success", "completion_s")

    #: the protocol groups the world runs: ``roundtrip`` is left out, since in the world every
    #: observation goes through the taxels (its nominal group is the round trip)
    groups = ("nominal", "ood", "masked")

    def referee(self, task, j, model):
        return InsertionReferee.of_task(task, j, model)

    def record(self, world, steps, dt):
        rec = super().record(world, steps, dt)
        ref = world.referee
        rec["success"] = bool(ref.success)
        rec["completion_s"] = float(ref.success_time) if ref.success else math.nan
        rec["failure"] = ref.failure
        return rec

    def cell(self, row):
        if row is None:
            return "–"
        ct = ("–" if math.isnan(row["completion_mean"])
              else f"{row['completion_mean']:.2f} ± {row['completion_std']:.2f} s")
        return f"{row['success_rate']:.2f}, {ct} (n={row['trials']})"

    def score(self, row):
        return row["success_rate"]

    def describe(self, rec):
        if rec["success"]:
            return f"inserted at {rec['completion_s']:.2f} s"
        if rec["terminated"]:
            return f"{rec['failure']} at {rec['time_s']:.2f} s"
        return f"held to the cap {rec['time_s']:.2f} s"


WORLD_TASKS = {t.name: t for t in (BalanceWorld(), InsertionWorld())}


def world_task(name: str) -> WorldTask:
    """The :class:`WorldTask` of a run's task name (``RunConfig.task``)."""
    short = str(name).split(":")[-1]
    if short not in WORLD_TASKS:
        raise ValueError(f"task: {name!r} has no emulated world; expected one of {sorted(WORLD_TASKS)}")
    return WORLD_TASKS[short]
