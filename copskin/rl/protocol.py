"""The paper's evaluation protocol (App. E / ``paper_spec.md`` §G) as data, and its rollouts.

A protocol is a list of :class:`Condition` (name, summary group, ``tasks.make`` overrides) and
a metric kind:

- ``time_to_fall`` (ball balancing): per trial, the time (s) until the episode terminates
  for a task reason (the ball fell); a trial that reaches the episode cap scores the cap
  (the balance task runs its evaluation balls with ``episode_s = eval_cap_s``, 20 s).
  Conditions: one per evaluation ball (``ball=<name>``); summary: ``overall``.
- ``success`` (insertion): per trial, success (the task's ``last_success`` for the episode
  that ended — insertion keeps it across its auto-reset —, or its ``success()`` flag at the
  step the episode ended, or — for a task with neither — a task termination that is not a
  divergence) and the completion time (s; the task's ``last_time``, else the end time) of
  successful trials. Every condition runs with ``episode_s = eval_cap_s`` (the task config's,
  30 s, not the 10 s training episode). Conditions: one per shape,
  in four groups: ``nominal``, ``ood`` (``init="ood"``), ``masked`` (``taxel_mask=0.4``:
  40 % of the raw taxels dropped every step, the CoP re-estimated from the rest) and
  ``roundtrip`` (``round_trip=True``: the same ``cop_to_taxels`` → ``taxels_to_cop`` round
  trip with no taxel dropped, so ``masked`` against ``roundtrip`` is the mask's effect alone);
  summary: each group overall.

:attr:`Protocol.eval_cap_s` records the cap (s) the conditions run with (``copskin eval``
writes it into ``results.json``).

Every trial is one environment; the ``trials`` environments of a condition run as one batch,
seeded ``seed + 10_000 + condition index`` (never the training seeds; ``roundtrip`` comes last,
so the other conditions keep their indices), with the deterministic
policy (the Gaussian's mean) and the recurrent state reset at each trial start. Only each
environment's first episode counts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import torch

from copskin import tasks

from .runner import base_env, task_name

__all__ = ["Condition", "Protocol", "protocol_for", "rollout", "summarize", "EVAL_SEED_OFFSET"]

EVAL_SEED_OFFSET = 10_000


@dataclass
class Condition:
    name: str
    group: str = "nominal"
    overrides: dict = field(default_factory=dict)


@dataclass
class Protocol:
    """``kind``: ``time_to_fall`` | ``success``; ``trials`` per condition; ``eval_cap_s``: the
    episode cap (s) of the conditions (recorded; None when unknown)."""

    kind: str
    conditions: list[Condition]
    trials: int = 10
    eval_cap_s: float | None = None

    def validate(self) -> None:
        if self.kind not in ("time_to_fall", "success"):
            raise ValueError(f"Protocol kind: expected 'time_to_fall' or 'success', got {self.kind!r}")
        if int(self.trials) < 1:
            raise ValueError(f"Protocol trials: expected >= 1, got {self.trials}")
        if not self.conditions:
            raise ValueError("Protocol conditions: expected at least one condition")


def _task_module(task: str):
    import importlib

    return importlib.import_module(tasks.TASKS[task_name(task)].split(":")[0])


def _names(obj) -> list[str]:
    if isinstance(obj, dict):
        return list(obj)
    return [getattr(o, "name", o) for o in obj]


def _eval_cap(task: str, task_overrides: dict | None) -> float | None:
    """``eval_cap_s`` of ``task``'s config under ``task_overrides`` (validated), None if it has none."""
    cfg = tasks.make_config(task_name(task), num_envs=1, **dict(task_overrides or {}))
    cap = getattr(cfg, "eval_cap_s", None)
    return None if cap is None else float(cap)


def protocol_for(task: str, trials: int = 10, mask: float = 0.4, task_overrides: dict | None = None) -> Protocol:
    """The paper's protocol for ``task``: ``balance`` → time-to-fall per evaluation ball (the
    task module's ``EVAL_BALLS``, else its ``BALLS`` other than ``"train"``); ``insertion`` → success per shape (``SHAPES``), nominal /
    OOD init / ``mask`` masked taxels / unmasked round trip, each with the override ``episode_s =
    eval_cap_s``; any other task → time-to-fall on its nominal config.

    ``task_overrides`` (a run's ``task_overrides``, plus any given to ``copskin eval --set``) are
    where ``eval_cap_s`` is read from (else the task config's default); they are not added to
    the conditions."""
    short = task.split(":")[-1]
    if task == "balance":
        mod = _task_module(task)
        balls = getattr(mod, "EVAL_BALLS", None)
        if balls is None and getattr(mod, "BALLS", None) is not None:
            balls = [b for b in _names(mod.BALLS) if b != "train"]
        if not balls:
            raise ValueError("protocol balance: the balance task module defines no evaluation balls "
                             "(EVAL_BALLS, or BALLS besides 'train')")
        # the balance task itself runs an evaluation ball with episode_s = eval_cap_s
        return Protocol("time_to_fall", [Condition(b, "balls", {"ball": b}) for b in _names(balls)], trials,
                        eval_cap_s=_eval_cap(task, task_overrides))
    if task == "insertion":
        mod = _task_module(task)
        shapes = getattr(mod, "SHAPES", None)
        if shapes is None:
            from copskin.tasks.shapes import SHAPES as shapes
        cap = _eval_cap(task, task_overrides)
        conds = [Condition(s, "nominal", {"shape": s}) for s in _names(shapes)]
        conds += [Condition(f"ood/{s}", "ood", {"shape": s, "init": "ood"}) for s in _names(shapes)]
        conds += [Condition(f"masked/{s}", "masked", {"shape": s, "taxel_mask": mask}) for s in _names(shapes)]
        conds += [Condition(f"roundtrip/{s}", "roundtrip", {"shape": s, "round_trip": True}) for s in _names(shapes)]
        for c in conds:
            c.overrides["episode_s"] = cap
        return Protocol("success", conds, trials, eval_cap_s=cap)
    return Protocol("time_to_fall", [Condition(short, "nominal", {})], trials)


def rollout(policy, env, max_steps: int | None = None) -> dict[str, torch.Tensor]:
    """Run every environment of ``env`` through its first episode with ``policy``
    (an rsl-rl inference model: ``policy(obs)``, ``policy.reset(dones)``).

    Returns per environment ``(E,)`` tensors: ``steps`` (control steps of the first episode),
    ``time_s`` (steps × control period), ``terminated`` (a task reason), ``time_out``,
    ``diverged``, ``success`` (the task's per-env ``last_success`` after the episode ended, or
    its ``success()`` at the end step, else ``terminated & ~diverged``), ``completion_s`` (the
    task's ``last_time`` or the end time, for successes; NaN otherwise), ``reward`` (the
    episode's summed reward)."""
    task = base_env(env)
    E = task.num_envs
    cap = int(max_steps if max_steps is not None else task.max_episode_length)
    # per-env outcome of the episode that just ended, kept by the task across its auto-reset
    # (insertion: ``last_success`` / ``last_time``), else a ``success()`` flag read before the reset
    has_last = isinstance(getattr(task, "last_success", None), torch.Tensor)
    has_success = not has_last and callable(getattr(task, "success", None))
    flag = {"success": torch.zeros(E, dtype=torch.bool)}
    if has_success:
        orig_terminated = task.terminated

        def terminated():
            flag["success"] = torch.as_tensor(task.success()).to(torch.bool).clone()
            return orig_terminated()

        task.terminated = terminated
    out = {k: torch.zeros(E, dtype=torch.bool) for k in ("terminated", "time_out", "diverged", "success", "done")}
    steps = torch.zeros(E, dtype=torch.long)
    completion = torch.full((E,), float("nan"), dtype=torch.float64)
    reward = torch.zeros(E, dtype=torch.float64)
    policy.reset()
    obs = env.get_observations()
    try:
        with torch.inference_mode():
            for _ in range(cap + 1):
                actions = policy(obs)
                obs, rew, dones, extras = env.step(actions)
                live = ~out["done"]
                steps += live.long()
                reward += torch.where(live, rew.double(), 0.0)
                d = dones.bool() & live
                if bool(d.any()):
                    div = extras.get("diverged", torch.zeros(E, dtype=torch.bool)).bool()
                    term = extras.get("terminated", dones.bool() & ~extras["time_outs"].bool()).bool()
                    out["diverged"] |= d & div
                    out["terminated"] |= d & term & ~div
                    out["time_out"] |= d & extras["time_outs"].bool()
                    if has_last:
                        succ = task.last_success.bool().clone()
                        completion = torch.where(d & succ, task.last_time.to(torch.float64), completion)
                    else:
                        succ = flag["success"] if has_success else term & ~div
                        completion = torch.where(d & succ, steps.double() * task.control_dt, completion)
                    out["success"] |= d & succ & ~div
                    out["done"] |= d
                policy.reset(dones)
                if bool(out["done"].all()):
                    break
    finally:
        if has_success:
            del task.terminated
    if not bool(out["done"].all()):
        raise RuntimeError(f"rollout: {int((~out['done']).sum())} environments did not end within {cap} steps")
    res = {k: v for k, v in out.items() if k != "done"}
    res["steps"] = steps
    res["time_s"] = steps.double() * task.control_dt
    res["completion_s"] = torch.where(res["success"], completion, float("nan"))
    res["reward"] = reward
    return res


def _mean_std(x: list[float]) -> tuple[float, float]:
    if not x:
        return math.nan, math.nan
    t = torch.tensor(x, dtype=torch.float64)
    return float(t.mean()), float(t.std(unbiased=False))


def group_label(group: str) -> str:
    """The condition name of a group's pooled row: ``overall`` for the nominal / balls group,
    else ``<group> overall``."""
    return "overall" if group in ("nominal", "balls") else f"{group} overall"


def summarize(kind: str, trials: dict[str, dict[str, list]], groups: dict[str, str]) -> list[dict]:
    """Rows per condition and per group (``overall`` rows pooled over a group's trials).

    ``time_to_fall`` rows: ``time_to_fall_mean``/``_std`` (s), ``fell`` (fraction);
    ``success`` rows: ``success_rate``, ``completion_mean``/``_std`` (s, successful trials)."""
    def row(name, group, recs):
        t = [x for r in recs for x in r["time_s"]]
        n = len(t)
        d = {"condition": name, "group": group, "trials": n,
             "diverged": sum(x for r in recs for x in r["diverged"])}
        if kind == "time_to_fall":
            m, s = _mean_std(t)
            d.update(time_to_fall_mean=m, time_to_fall_std=s,
                     fell=sum(x for r in recs for x in r["terminated"]) / max(n, 1))
        else:
            succ = [x for r in recs for x in r["success"]]
            ct = [ti for r in recs for ti, ok in zip(r.get("completion_s", r["time_s"]), r["success"]) if ok]
            m, s = _mean_std(ct)
            d.update(success_rate=sum(succ) / max(n, 1), completion_mean=m, completion_std=s)
        return d

    rows = [row(name, groups[name], [rec]) for name, rec in trials.items()]
    for g in dict.fromkeys(groups.values()):
        names = [n for n in trials if groups[n] == g]
        rows.append(row(group_label(g), g, [trials[n] for n in names]))
    return rows
