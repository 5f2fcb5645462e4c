"""Latent collection: roll out a trained run's policy and record its latent, the task state and
the task variables, as a :class:`~copskin.analysis.latents.LatentSet`.

For a run directory (``run.yaml`` + ``model_<k>.pt``) :func:`collect_latents` builds the run's
environment (``make_env``: the task, its representation, the history wrapper of an MLP run) with
``batch`` environments and rolls the *deterministic* policy (the Gaussian's mean) for ``T =
round(seconds / control_dt)`` control steps per chunk, ``ceil(N / batch)`` chunks, every chunk
starting with a full ``env.reset()`` (fresh randomization draws from the task's generator) and
a zeroed recurrent state. At control step ``t`` (``t = 0 … T−1``, time ``t · dt``):

1. the task state ``s_t`` is read (``task.probe_state()``: for ball balancing the ball's position
   and velocity in the plate's xy-plane, plate frame, relative to the plate centre —
   :meth:`~copskin.tasks.balance.BalanceTask.goal_velocity` states the velocity's definition);
2. the policy acts on the observation ``o_t`` (which was observed at state ``s_t``) and the
   latent ``z_t`` is read: for a recurrent actor its hidden state after the step,
   ``z_t = h_t = GRU(o_t, h_{t−1})`` (last layer; for an LSTM the ``h`` part), the input of the
   actor's MLP head; for an MLP actor (``arch="mlp"``, history-stacked input) the activations of
   its **last hidden layer** (the input of the output layer), read by a forward pre-hook;
3. the environment steps; a ``done`` (the ball fell, a time-out, a divergence) ends the
   trajectory: ``alive[t' > t] = False`` (the environment auto-resets and runs on as padding,
   zeros in the saved arrays, never read by an analysis; once every trajectory of a chunk
   has ended, the chunk stops early).

The episode cap is raised to ``seconds + 1`` s so a trajectory ends only by a task reason.
Per trajectory, ``variables`` holds ``task.task_variables()`` read at ``t = 0`` (for balance:
ball and plate mass, frictions, the drawn initial ball offset) and ``fell`` / ``diverged`` /
``time_out`` (0/1: how it ended, if it did). ``fix`` (e.g. ``{"ball_mass": (0.15, 0.15)}``)
are task overrides applied to every trajectory (the mass analysis fixes the ball mass).
Seeds: the environments use ``run seed + seed_offset`` (default 20 000: never a training or
evaluation seed).
"""

from __future__ import annotations

import contextlib
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch

from copskin.rl.config import RunConfig
from copskin.rl.runner import base_env, latest_checkpoint, load_policy, make_env

from .latents import LatentSet

__all__ = ["CollectConfig", "collect_latents", "LatentReader", "COLLECT_SEED_OFFSET"]

COLLECT_SEED_OFFSET = 20_000


@dataclass
class CollectConfig:
    """How to collect: ``trajectories`` of ``seconds`` each, ``batch`` environments at a time,
    environment seed ``run seed + seed_offset``, ``overrides`` for the task (e.g. a fixed ball
    mass), ``critic``: also record the critic's recurrent state (recurrent critics only; an MLP
    critic records nothing), ``checkpoint``: a file (default the run's newest)."""

    trajectories: int = 100
    seconds: float = 5.0
    batch: int = 100
    seed_offset: int = COLLECT_SEED_OFFSET
    overrides: dict = field(default_factory=dict)
    critic: bool = False
    checkpoint: str | None = None

    def validate(self) -> None:
        if int(self.trajectories) < 1:
            raise ValueError(f"CollectConfig trajectories: expected >= 1, got {self.trajectories}")
        if not self.seconds > 0:
            raise ValueError(f"CollectConfig seconds: expected a positive duration (s), got {self.seconds}")
        if int(self.batch) < 1:
            raise ValueError(f"CollectConfig batch: expected >= 1 environments, got {self.batch}")

    def to_dict(self) -> dict:
        d = asdict(self)
        d["overrides"] = {k: list(v) if isinstance(v, tuple) else v for k, v in self.overrides.items()}
        return d


class LatentReader:
    """Reads a policy's latent after each forward pass (module docstring, step 2).

    ``LatentReader(model)``: for a recurrent rsl-rl model (``is_recurrent``) ``read()`` returns
    ``model.get_hidden_state()`` of the last layer ``(E, H)``; for an MLP model, the input of
    its last ``nn.Linear`` seen by the latest forward pass ``(E, H_last)``."""

    def __init__(self, model):
        self.model = model
        self.recurrent = bool(getattr(model, "is_recurrent", False))
        self.kind = "rnn_hidden" if self.recurrent else "mlp_last_hidden"
        self._last = None
        self._hook = None
        if not self.recurrent:
            linears = [m for m in model.mlp.modules() if isinstance(m, torch.nn.Linear)]
            if len(linears) < 2:
                raise ValueError("policy: an MLP actor without a hidden layer has no latent to record")
            self._hook = linears[-1].register_forward_pre_hook(self._grab)

    def _grab(self, module, inputs):
        self._last = inputs[0].detach()

    def read(self) -> torch.Tensor:
        if self.recurrent:
            h = self.model.get_hidden_state()
            if isinstance(h, tuple):  # LSTM: (h, c)
                h = h[0]
            if h is None:
                raise RuntimeError("policy: the recurrent state is empty (read it after a forward pass)")
            return h[-1].detach()
        if self._last is None:
            raise RuntimeError("policy: no forward pass seen yet")
        return self._last

    def close(self) -> None:
        if self._hook is not None:
            self._hook.remove()
            self._hook = None


def _task_hooks(task):
    for name in ("probe_state", "task_variables"):
        if not callable(getattr(task, name, None)):
            raise ValueError(f"task {type(task).__name__}: the latent analysis needs a {name}() method "
                             f"({{name: (N,) tensor}}); ball balancing has one")


def collect_latents(run_dir, cfg: CollectConfig | None = None, console=None, description: str = "collect") -> LatentSet:
    """Collect ``cfg.trajectories`` trajectories of run ``run_dir`` (module docstring)."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    cfg = cfg or CollectConfig()
    cfg.validate()
    run_dir = Path(run_dir)
    if not (run_dir / "run.yaml").exists():
        raise ValueError(f"run_dir: expected a run directory with run.yaml, got {run_dir}")
    rcfg = RunConfig.load(run_dir / "run.yaml")
    ckpt = Path(cfg.checkpoint) if cfg.checkpoint is not None else latest_checkpoint(run_dir)
    n_total, batch = int(cfg.trajectories), min(int(cfg.batch), int(cfg.trajectories))
    overrides = dict(cfg.overrides)
    overrides.setdefault("episode_s", float(cfg.seconds) + 1.0)
    env = make_env(rcfg, seed_offset=int(cfg.seed_offset), num_envs=batch, **overrides)
    task = base_env(env)
    _task_hooks(task)
    torch.set_num_threads(int(rcfg.torch_threads))
    _, _, runner, policy = load_policy(run_dir, ckpt, env=env)
    critic = runner.alg.critic if cfg.critic else None
    if critic is not None and not getattr(critic, "is_recurrent", False):
        critic = None  # an MLP critic has no state worth recording beyond the actor's
    actor_reader = LatentReader(policy)
    critic_reader = LatentReader(critic) if critic is not None else None
    dt = float(task.control_dt)
    T = int(round(cfg.seconds / dt))
    if T < 1:
        raise ValueError(f"seconds: expected at least one control period ({dt} s), got {cfg.seconds}")
    chunks = math.ceil(n_total / batch)
    lat, crit, states, alive, variables = [], [], [], [], {}
    names = None
    progress = None
    if console is not False:
        progress = Progress(TextColumn(f"{description} {run_dir.name}"), BarColumn(), MofNCompleteColumn(),
                            TextColumn("steps"), TimeRemainingColumn(), console=console, transient=False)
    try:
        with progress if progress is not None else contextlib.nullcontext():
            bar = progress.add_task(description, total=chunks * T) if progress is not None else None
            for c in range(chunks):
                obs, _ = env.reset()
                policy.reset()
                if critic is not None:
                    critic.reset()
                live = torch.ones(batch, dtype=torch.bool)
                how = {k: torch.zeros(batch, dtype=torch.bool) for k in ("fell", "diverged", "time_out")}
                for k, v in task.task_variables().items():
                    variables.setdefault(k, []).append(v.detach().double().numpy().copy())
                z_c, zc_c, s_c, a_c = [], [], [], []
                with torch.no_grad():  # (not inference_mode: the task keeps tensors across resets)
                    for t in range(T):
                        st = task.probe_state()
                        if names is None:
                            names = tuple(st)
                        s = torch.stack([st[k].double() for k in names], -1)
                        actions = policy(obs)
                        z = actor_reader.read().float()
                        if critic is not None:
                            critic(obs)
                            zc_c.append(torch.where(live[:, None], critic_reader.read().float(), 0.0))
                        z_c.append(torch.where(live[:, None], z, 0.0))
                        s_c.append(torch.where(live[:, None], s, 0.0))
                        a_c.append(live.clone())
                        obs, _, dones, extras = env.step(actions)
                        d = dones.bool() & live
                        div = extras.get("diverged", torch.zeros_like(d)).bool()
                        how["diverged"] |= d & div
                        how["time_out"] |= d & extras["time_outs"].bool() & ~div
                        term = extras.get("terminated", dones.bool() & ~extras["time_outs"].bool()).bool()
                        how["fell"] |= d & term & ~div
                        live &= ~dones.bool()
                        policy.reset(dones)
                        if critic is not None:
                            critic.reset(dones)
                        if bar is not None:
                            progress.update(bar, advance=1)
                        if not live.any():  # every trajectory of the chunk ended: the rest is padding
                            if bar is not None:
                                progress.update(bar, advance=T - 1 - t)
                            break
                pad = T - len(z_c)
                z_c += [torch.zeros_like(z_c[0])] * pad
                s_c += [torch.zeros_like(s_c[0])] * pad
                a_c += [torch.zeros_like(a_c[0])] * pad
                if critic is not None:
                    zc_c += [torch.zeros_like(zc_c[0])] * pad
                lat.append(torch.stack(z_c, 1).numpy())
                states.append(torch.stack(s_c, 1).numpy())
                alive.append(torch.stack(a_c, 1).numpy())
                if critic is not None:
                    crit.append(torch.stack(zc_c, 1).numpy())
                for k, v in how.items():
                    variables.setdefault(k, []).append(v.double().numpy())
    finally:
        actor_reader.close()
        if critic_reader is not None:
            critic_reader.close()
    cut = lambda parts: np.concatenate(parts)[:n_total]  # noqa: E731
    meta = {"run": str(run_dir), "checkpoint": ckpt.name, "task": rcfg.task, "obs": rcfg.obs, "arch": rcfg.arch,
            "history": int(rcfg.history), "latent": actor_reader.kind, "state_frame": "plate (xy-plane), "
            "relative to the plate centre; m and m/s" if rcfg.task == "balance" else "task-defined",
            "collect": cfg.to_dict(), "seed": int(rcfg.seed) + int(cfg.seed_offset)}
    return LatentSet(cut(lat), cut(states), names, dt, cut(alive), None, meta,
                     {k: cut(v) for k, v in variables.items()}, cut(crit) if crit else None)
