"""Batched manipulation tasks (ball balancing, peg-in-hole insertion) for rsl-rl 5.x.

``make(name, num_envs, obs, seed, **overrides)`` is the public entry point::

    from copskin import tasks
    env = tasks.make("balance", num_envs=64, obs="cop", seed=0, ball="train")
    obs = env.get_observations()          # TensorDict: actor, critic
    obs, rew, dones, extras = env.step(actions)

``overrides`` set fields of the task's config (a :class:`~copskin.tasks.config.TaskConfig`
subclass, :func:`~copskin.tasks.config.apply_overrides`): dotted keys reach any nested field
(``**{"rewards.goal_distance.weight": 2.0}``, ``copskin train --set
rewards.goal_distance.weight=2``); names of :class:`~copskin.tasks.observations.ObsConfig`
fields (``modules``, ``normal_only``, ``taxel_mask``, ``joint_delay``, ``contact_delay``,
``noise`` — a ``NoiseConfig`` or a bool) go to its ``observation`` part, names of its
randomization table (``ball_mass``, ``peg_friction`` ...) to ``randomization``. The shared pipeline: :mod:`.actions`, :mod:`.observations`,
:mod:`.noise`, :mod:`.delay`, :mod:`.base` (the hooks a task implements).
"""

from __future__ import annotations

import importlib

__all__ = ["make", "register", "TASKS", "make_config"]

#: task name -> "module:Class"; modules are imported on first use
TASKS: dict[str, str] = {
    "balance": "copskin.tasks.balance:BalanceTask",
    "insertion": "copskin.tasks.insertion:InsertionTask",
}


def register(name: str, target: str) -> None:
    """Add a task: ``target`` is ``"package.module:ClassName"`` (a :class:`~copskin.tasks.base.Task`)."""
    if ":" not in target:
        raise ValueError(f"register target: expected 'module:Class', got {target!r}")
    TASKS[name] = target


def task_class(name: str):
    if name not in TASKS:
        raise ValueError(f"task name: expected one of {sorted(TASKS)}, got {name!r}")
    mod, cls = TASKS[name].split(":")
    try:
        module = importlib.import_module(mod)
    except ModuleNotFoundError as exc:
        if exc.name == mod:
            raise ValueError(f"task {name!r}: its module {mod} is not available in this install") from None
        raise
    return getattr(module, cls)


def make_config(name: str, num_envs: int = 64, obs: str = "cop", seed: int = 0, **overrides):
    """The config :func:`make` would build (see the module docstring for ``overrides``)."""
    from .config import apply_overrides

    cfg = task_class(name).Config(num_envs=num_envs, obs=obs, seed=seed)
    apply_overrides(cfg, overrides)
    cfg.validate()
    return cfg


def make(name: str, num_envs: int = 64, obs: str = "cop", seed: int = 0, **overrides):
    """Build task ``name`` with ``num_envs`` environments, contact representation ``obs``
    (``base bin mag vec pos taxel cop``) and ``seed``; see the module docstring."""
    cfg = make_config(name, num_envs, obs, seed, **overrides)
    return task_class(name)(cfg)
