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


#: how a trajectory can end (module docstring, step 3), one 0/1 variable each
_ENDINGS = ("fell", "diverged", "time_out")


@dataclass
class _Rollout:
    """What a collection rolls: the run's environment ``env`` (``batch`` environments) and its
    task, the deterministic ``policy`` and the reader of its latent, the recurrent ``critic`` and
    its reader (``None`` unless recorded), ``T`` control steps of ``dt`` seconds per chunk."""

    env: object
    task: object
    policy: object
    actor_reader: LatentReader
    critic: object
    critic_reader: LatentReader | None
    batch: int
    dt: float
    T: int

    def close(self) -> None:
        self.actor_reader.close()
        if self.critic_reader is not None:
            self.critic_reader.close()


def _open_run(run_dir: Path, cfg: CollectConfig):
    """``(run config, checkpoint path, rollout)`` for ``run_dir``: the run's environment with
    ``min(batch, trajectories)`` environments, seed ``run seed + seed_offset``, ``cfg.overrides``
    and the episode cap raised to ``seconds + 1`` s (a trajectory ends only by a task reason);
    the policy of ``cfg.checkpoint`` (default the newest); ``T = round(seconds / control_dt)``."""
    if not (run_dir / "run.yaml").exists():
        raise ValueError(f"run_dir: expected a run directory with run.yaml, got {run_dir}")
    rcfg = RunConfig.load(run_dir / "run.yaml")
    ckpt = Path(cfg.checkpoint) if cfg.checkpoint is not None else latest_checkpoint(run_dir)
    batch = min(int(cfg.batch), int(cfg.trajectories))
    overrides = dict(cfg.overrides)
    overrides.setdefault("episode_s", float(cfg.seconds) + 1.0)
    env = make_env(rcfg, seed_offset=int(cfg.seed_offset), num_envs=batch, **overrides)
    task = base_env(env)
    _task_hooks(task)
    dt = float(task.control_dt)
    T = int(round(cfg.seconds / dt))
    if T < 1:
        raise ValueError(f"seconds: expected at least one control period ({dt} s), got {cfg.seconds}")
    torch.set_num_threads(int(rcfg.torch_threads))
    _, _, runner, policy = load_policy(run_dir, ckpt, env=env)
    critic = runner.alg.critic if cfg.critic else None
    if critic is not None and not getattr(critic, "is_recurrent", False):
        critic = None  # an MLP critic has no state worth recording beyond the actor's
    ro = _Rollout(env, task, policy, LatentReader(policy), critic, LatentReader(critic) if critic is not None else None,
                  batch, dt, T)
    return rcfg, ckpt, ro


def _record_endings(how: dict, dones: torch.Tensor, extras: dict, live: torch.Tensor) -> None:
    """Mark in ``how`` (``{ending: (E,) bool}``, in place) how the live trajectories that are
    ``done`` after this step ended: ``diverged`` (the simulation diverged), else ``time_out``
    (the episode cap), else ``fell`` (a task termination: ``extras["terminated"]``, or any done
    that is not a time-out when the task gives no such key). Ended trajectories are not live."""
    d = dones.bool() & live
    div = extras.get("diverged", torch.zeros_like(d)).bool()
    how["diverged"] |= d & div
    how["time_out"] |= d & extras["time_outs"].bool() & ~div
    term = extras.get("terminated", dones.bool() & ~extras["time_outs"].bool()).bool()
    how["fell"] |= d & term & ~div


def _stack_padded(steps: list, T: int) -> np.ndarray:
    """Per-step tensors ``(E, ...)`` stacked along time into ``(E, T, ...)``, zero (``False``)
    after an early end of the chunk."""
    steps = steps + [torch.zeros_like(steps[0])] * (T - len(steps))
    return torch.stack(steps, 1).numpy()


def _roll_chunk(ro: _Rollout, names, tick):
    """One chunk of ``ro.batch`` trajectories (module docstring, steps 1–3) from a full reset
    with zeroed recurrent states. Returns ``(arrays, variables, state names)``: ``arrays`` holds
    ``latents (E, T, H)``, ``states (E, T, D)`` (in ``names`` order, fixed by the first chunk),
    ``alive (E, T)`` and ``critic (E, T, H_c)`` or ``None`` — zero where not alive;
    ``variables``: the task variables at ``t = 0`` then the endings (0/1), ``(E,)`` each.
    ``tick(n)``: ``n`` control steps done (an early end ticks the rest)."""
    obs, _ = ro.env.reset()
    ro.policy.reset()
    if ro.critic is not None:
        ro.critic.reset()
    live = torch.ones(ro.batch, dtype=torch.bool)
    how = {k: torch.zeros(ro.batch, dtype=torch.bool) for k in _ENDINGS}
    variables = {k: v.detach().double().numpy().copy() for k, v in ro.task.task_variables().items()}
    z_c, zc_c, s_c, a_c = [], [], [], []
    with torch.no_grad():  # (not inference_mode: the task keeps tensors across resets)
        for t in range(ro.T):
            st = ro.task.probe_state()  # s_t, read before the policy acts on o_t
            if names is None:
                names = tuple(st)
            s = torch.stack([st[k].double() for k in names], -1)
            actions = ro.policy(obs)
            z = ro.actor_reader.read().float()  # z_t
            if ro.critic is not None:
                ro.critic(obs)
                zc_c.append(torch.where(live[:, None], ro.critic_reader.read().float(), 0.0))
            z_c.append(torch.where(live[:, None], z, 0.0))
            s_c.append(torch.where(live[:, None], s, 0.0))
            a_c.append(live.clone())
            obs, _, dones, extras = ro.env.step(actions)
            _record_endings(how, dones, extras, live)
            live &= ~dones.bool()
            ro.policy.reset(dones)
            if ro.critic is not None:
                ro.critic.reset(dones)
            tick(1)
            if not live.any():  # every trajectory of the chunk ended: the rest is padding
                tick(ro.T - 1 - t)
                break
    arrays = {"latents": _stack_padded(z_c, ro.T), "states": _stack_padded(s_c, ro.T),
              "alive": _stack_padded(a_c, ro.T), "critic": _stack_padded(zc_c, ro.T) if ro.critic is not None else None}
    variables.update({k: v.double().numpy() for k, v in how.items()})
    return arrays, variables, names


def _progress_ticker(progress, description: str, total: int):
    """``tick(n)``: advance the progress bar (if any) by ``n`` of ``total`` control steps."""
    if progress is None:
        return lambda n: None
    bar = progress.add_task(description, total=total)
    return lambda n: progress.update(bar, advance=n)


def collect_latents(run_dir, cfg: CollectConfig | None = None, console=None, description: str = "collect") -> LatentSet:
    """Collect ``cfg.trajectories`` trajectories of run ``run_dir`` (module docstring): open the
    run, roll ``ceil(N / batch)`` chunks, keep the first ``N`` trajectories."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    cfg = cfg or CollectConfig()
    cfg.validate()
    run_dir = Path(run_dir)
    rcfg, ckpt, ro = _open_run(run_dir, cfg)
    n_total = int(cfg.trajectories)
    chunks = math.ceil(n_total / ro.batch)
    parts, variables, names = [], {}, None
    progress = None
    if console is not False:
        progress = Progress(TextColumn(f"{description} {run_dir.name}"), BarColumn(), MofNCompleteColumn(),
                            TextColumn("steps"), TimeRemainingColumn(), console=console, transient=False)
    try:
        with progress if progress is not None else contextlib.nullcontext():
            tick = _progress_ticker(progress, description, chunks * ro.T)
            for _ in range(chunks):
                arrays, chunk_vars, names = _roll_chunk(ro, names, tick)
                parts.append(arrays)
                for k, v in chunk_vars.items():
                    variables.setdefault(k, []).append(v)
    finally:
        ro.close()
    cut = lambda key: np.concatenate([p[key] for p in parts])[:n_total]  # noqa: E731
    meta = {"run": str(run_dir), "checkpoint": ckpt.name, "task": rcfg.task, "obs": rcfg.obs, "arch": rcfg.arch,
            "history": int(rcfg.history), "latent": ro.actor_reader.kind, "state_frame": "plate (xy-plane), "
            "relative to the plate centre; m and m/s" if rcfg.task == "balance" else "task-defined",
            "collect": cfg.to_dict(), "seed": int(rcfg.seed) + int(cfg.seed_offset)}
    return LatentSet(cut("latents"), cut("states"), names, ro.dt, cut("alive"), None, meta,
                     {k: np.concatenate(v)[:n_total] for k, v in variables.items()},
                     cut("critic") if ro.critic is not None else None)
