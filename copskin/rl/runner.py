"""Training runs: environment construction, the rsl-rl runner, checkpoints, resume.

A run directory (``<out>/<task>/<obs>-<arch>-s<seed>/`` by default) holds:

=====================  ===================================================================
``run.yaml``           the :class:`~copskin.rl.config.RunConfig` (loadable back)
``task.yaml``          the task's full config (``TaskConfig.save``)
``model_<k>.pt``       rsl-rl checkpoints after iteration ``k`` (actor, critic, optimizer
                       incl. the adaptive learning rate, obs normalizers, ``iter``,
                       ``env_steps``); written to a temp file, flushed, renamed
``metrics.jsonl``      one JSON line per iteration (env steps, mean reward, losses, lr,
                       episode metrics, wall time), append-only, flushed each line
``train.log``          rsl-rl's console report per iteration
``events.out.*``       TensorBoard scalars (rsl-rl's logger)
=====================  ===================================================================

Resume (:func:`train` with ``resume=run_dir``) loads the newest checkpoint ``model_k.pt`` and
continues at iteration ``k + 1`` with the saved learning rate, optimizer moments and
normalizer statistics; environment steps keep counting from the checkpoint's.
Multi-GPU (``torchrun --nproc_per_node G -m copskin train ...``): :func:`resolve_device`
maps ``WORLD_SIZE > 1`` to ``cuda:LOCAL_RANK``; rsl-rl then all-reduces gradients (NCCL) and
only rank 0 writes; each rank's environments are seeded ``seed + RANK``.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import re
import statistics
import sys
import time
from pathlib import Path

import torch

import copskin
from copskin import tasks
from copskin.io.files import atomic_write_text

from .config import RunConfig
from .history import HistoryWrapper

__all__ = ["make_env", "resolve_device", "checkpoints", "latest_checkpoint", "train", "load_policy", "RunExistsError"]


class RunExistsError(ValueError):
    pass


def resolve_device(device: str, env: dict | None = None) -> str:
    """The torch device of this process: ``device`` unless ``WORLD_SIZE > 1`` (torchrun), where
    ``cuda`` becomes ``cuda:LOCAL_RANK`` (rsl-rl requires exactly that; NCCL) and ``cpu`` stays
    (data-parallel CPU processes over gloo, :func:`_runner_class`)."""
    env = os.environ if env is None else env
    world = int(env.get("WORLD_SIZE", "1"))
    if world <= 1 or device == "cpu":
        return device
    if not device.startswith("cuda"):
        raise ValueError(f"device: multi-process training (WORLD_SIZE={world}) needs --device cuda or cpu, "
                         f"got {device!r}")
    return f"cuda:{int(env.get('LOCAL_RANK', '0'))}"


def task_name(task: str) -> str:
    """Register ``"package.module:Class"`` task targets on the fly; return the registry name."""
    if ":" in task and task not in tasks.TASKS:
        tasks.register(task, task)
    return task


def make_env(cfg: RunConfig, seed_offset: int = 0, **overrides):
    """The run's VecEnv: ``tasks.make(task, num_envs, obs, seed + seed_offset, nthread, **task_overrides)``,
    wrapped in :class:`~copskin.rl.history.HistoryWrapper` for ``arch="mlp"`` with ``history > 1``.
    ``overrides`` (e.g. an evaluation condition) update the task overrides.

    Physics: ``backend`` in ``overrides``, else ``"batch"`` — evaluation, checks and analysis run
    on the CPU reference physics on any machine; :func:`train` passes ``backend=cfg.backend``.
    With ``"warp"`` the physics runs on the learner's GPU (``cuda:LOCAL_RANK`` under torchrun)
    unless ``warp_device`` is given."""
    kw = dict(cfg.task_overrides)
    kw.update(overrides)
    kw.setdefault("nthread", cfg.nthread)
    kw.setdefault("backend", "batch")
    if kw["backend"] == "warp" and cfg.device.startswith("cuda"):
        kw.setdefault("warp_device", resolve_device(cfg.device))  # "cuda" or "cuda:K"
    num_envs = kw.pop("num_envs", cfg.num_envs)
    env = tasks.make(task_name(cfg.task), num_envs=num_envs, obs=cfg.obs, seed=cfg.seed + seed_offset, **kw)
    if cfg.arch == "mlp" and cfg.history > 1:
        env = HistoryWrapper(env, cfg.history)
    return env


def base_env(env):
    """The task under an optional :class:`~copskin.rl.history.HistoryWrapper`."""
    return env.env if isinstance(env, HistoryWrapper) else env


def checkpoints(run_dir) -> list[tuple[int, Path]]:
    """``[(k, model_k.pt), ...]`` sorted by iteration."""
    out = []
    for p in Path(run_dir).glob("model_*.pt"):
        m = re.fullmatch(r"model_(\d+)\.pt", p.name)
        if m:
            out.append((int(m.group(1)), p))
    return sorted(out)


def latest_checkpoint(run_dir) -> Path:
    cps = checkpoints(run_dir)
    if not cps:
        raise ValueError(f"run directory {run_dir}: expected model_<k>.pt checkpoints, found none")
    return cps[-1][1]


def _runner_class(distillation: bool = False):
    from rsl_rl.runners import DistillationRunner, OnPolicyRunner

    class Runner(DistillationRunner if distillation else OnPolicyRunner):
        """rsl-rl's runner with atomic checkpoints that also record the environment steps, and
        multi-process training on the CPU: under torchrun with device ``cpu`` the ranks join a
        gloo process group (rsl-rl itself only knows NCCL on ``cuda:LOCAL_RANK``); gradients,
        normalizers and the adaptive learning rate are then reduced exactly as on GPUs."""

        def _configure_multi_gpu(self) -> None:
            world = int(os.getenv("WORLD_SIZE", "1"))
            if world <= 1 or str(self.device) != "cpu":
                return super()._configure_multi_gpu()
            self.gpu_world_size, self.is_distributed = world, True
            self.gpu_local_rank = int(os.getenv("LOCAL_RANK", "0"))
            self.gpu_global_rank = int(os.getenv("RANK", "0"))
            self.cfg["multi_gpu"] = {"global_rank": self.gpu_global_rank, "local_rank": self.gpu_local_rank,
                                     "world_size": world}
            if not torch.distributed.is_initialized():
                torch.distributed.init_process_group(backend="gloo", rank=self.gpu_global_rank, world_size=world)

        def save(self, path: str, infos: dict | None = None) -> None:
            saved = self.alg.save()
            saved["iter"] = self.current_learning_iteration
            saved["env_steps"] = int(self.logger.tot_timesteps)
            saved["wall_s"] = float(self.logger.tot_time)
            saved["infos"] = infos
            tmp = f"{path}.tmp"
            with open(tmp, "wb") as fh:
                torch.save(saved, fh)
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, path)

    return Runner


def build_runner(cfg: RunConfig, env, log_dir: str | None, device: str):
    """An rsl-rl ``OnPolicyRunner`` (its construction report is swallowed)."""
    with contextlib.redirect_stdout(io.StringIO()):
        return _runner_class(cfg.algorithm == "distillation")(env, cfg.rsl_rl_dict(), log_dir=log_dir, device=device)


def _episode_means(ep_extras: list[dict]) -> dict[str, float]:
    acc: dict[str, list[float]] = {}
    for d in ep_extras:
        for k, v in d.items():
            v = torch.as_tensor(v, dtype=torch.float64).flatten()
            if v.numel():
                acc.setdefault(k, []).extend(v.tolist())
    return {k.lstrip("/"): float(sum(v) / len(v)) for k, v in acc.items() if v}


def initialize(runner, cfg: RunConfig, device: str) -> None:
    """A new run's starting weights: the teacher of a distillation run (``cfg.teacher``, a PPO
    checkpoint whose actor becomes the frozen teacher), and ``cfg.init_from`` (a checkpoint whose
    distilled student or actor becomes this run's actor, normalizer and action std included)."""
    if cfg.algorithm == "distillation":
        path = Path(cfg.teacher)
        if not path.is_file():
            raise ValueError(f"teacher: expected a checkpoint file (model_<k>.pt), got {path}")
        runner.load(str(path), load_cfg={"teacher": True}, map_location=device)
    if cfg.init_from:
        path = Path(cfg.init_from)
        if not path.is_file():
            raise ValueError(f"init_from: expected a checkpoint file (model_<k>.pt), got {path}")
        d = torch.load(path, map_location=device, weights_only=False)
        sd = d.get("student_state_dict") or d.get("actor_state_dict")
        if sd is None:
            raise ValueError(f"init_from {path}: expected a checkpoint with a student or actor state dict")
        actor = runner.alg._raw_student if cfg.algorithm == "distillation" else runner.alg._raw_actor
        try:
            actor.load_state_dict(sd)
        except RuntimeError as exc:
            raise ValueError(f"init_from {path}: its network does not match this run's actor ({exc})") from None
        if cfg.init_from_std > 0:
            set_action_std(actor, cfg.init_from_std)


def set_action_std(actor, std: float) -> None:
    """Set every action's Gaussian std of ``actor`` to ``std`` (rsl-rl's ``GaussianDistribution``:
    ``std_param``, or ``log_std_param`` for its log parametrization)."""
    dist = getattr(actor, "distribution", None)
    param = getattr(dist, "std_param", None)
    if param is None and getattr(dist, "log_std_param", None) is not None:
        param, std = dist.log_std_param, math.log(std)
    if param is None:
        raise ValueError("init_from_std: this actor has no Gaussian action std (distribution.std_param)")
    with torch.no_grad():
        param.fill_(std)


def freeze_actor(alg, frozen: bool) -> None:
    """Critic warm-up of a PPO run: with ``frozen`` the actor's parameters (action std included)
    get no gradient, its observation normalizer stops learning, and the learning rate is held at its initial value (the adaptive schedule
    would raise it while the KL is 0); ``frozen=False`` restores both."""
    for p in alg._raw_actor.parameters():
        p.requires_grad_(not frozen)
    norm = getattr(alg._raw_actor, "obs_normalizer", None)
    if norm is not None and hasattr(norm, "until"):  # rsl-rl's EmpiricalNormalization learns until count >= until
        if frozen:
            alg._norm_until_saved = getattr(alg, "_norm_until_saved", norm.until)
            norm.until = 0
        elif hasattr(alg, "_norm_until_saved"):
            norm.until = alg._norm_until_saved
    if frozen:
        alg._schedule_saved = getattr(alg, "_schedule_saved", alg.schedule)
        alg.schedule = "fixed"
    elif hasattr(alg, "_schedule_saved"):
        alg.schedule = alg._schedule_saved


def apply_curriculum(cfg: RunConfig, env, iteration: int) -> float | None:
    """Set the task's difficulty for learning iteration ``iteration`` from ``cfg.curriculum``
    (:meth:`copskin.tasks.base.Task.set_difficulty`); returns the level, or None when the run
    has no curriculum."""
    if not cfg.curriculum.enabled:
        return None
    level = cfg.curriculum.level(int(iteration))
    base_env(env).set_difficulty(level)
    return level


def _instrument(runner, run_dir: Path, progress, bar: dict, wall0: float, env_steps0: int, wall_s0: float,
                cfg: RunConfig | None = None, stage: str | None = None):
    """Wrap the runner's per-iteration log: rsl-rl's text → train.log, a JSON line →
    metrics.jsonl, and a progress-bar advance; the curriculum's level for the next iteration
    is set here (logged as ``difficulty``), and ``stage`` (a recipe's stage) is logged."""
    logger = runner.logger
    state = {"last": None}
    if cfg is not None:
        apply_curriculum(cfg, runner.env, runner.current_learning_iteration)
    orig = logger.log
    if logger.disable_logs:  # torchrun ranks other than 0: rsl-rl logs nothing there, neither do we
        if cfg is not None and cfg.curriculum.enabled:
            def log_rank(**kw):
                orig(**kw)
                apply_curriculum(cfg, runner.env, int(kw["it"]) + 1)
            logger.log = log_rank
        return state, ()
    metrics = open(run_dir / "metrics.jsonl", "a", buffering=1)
    text = open(run_dir / "train.log", "a", buffering=1)
    logger.tot_timesteps = env_steps0
    logger.tot_time = wall_s0

    def log(**kw):
        episode = _episode_means(logger.ep_extras)
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf):
            orig(**kw)
        text.write(re.sub(r"\x1b\[[0-9;]*m", "", buf.getvalue()))
        losses = {k: float(v) for k, v in kw["loss_dict"].items()}
        row = {"iteration": int(kw["it"]), "env_steps": int(logger.tot_timesteps),
               "wall_s": round(time.time() - wall0 + wall_s0, 3),
               "mean_reward": statistics.mean(logger.rewbuffer) if logger.rewbuffer else None,
               "mean_episode_length": statistics.mean(logger.lenbuffer) if logger.lenbuffer else None,
               "learning_rate": float(kw["learning_rate"]), "action_std": float(kw["action_std"].detach().mean()),
               "fps": (runner.cfg["num_steps_per_env"] * runner.env.num_envs) / max(kw["collect_time"] + kw["learn_time"], 1e-9),
               "collect_s": kw["collect_time"], "learn_s": kw["learn_time"],
               "loss": losses, "episode": episode}
        if cfg is not None and cfg.algorithm == "ppo" and int(kw["it"]) + 1 == cfg.critic_warmup:
            freeze_actor(runner.alg, False)
        if cfg is not None and cfg.curriculum.enabled:
            row["difficulty"] = base_env(runner.env).difficulty
            apply_curriculum(cfg, runner.env, int(kw["it"]) + 1)
        if stage is not None:
            row["stage"] = stage
        bad = [k for k, v in losses.items() if not torch.isfinite(torch.tensor(v))]
        metrics.write(json.dumps(row) + "\n")
        state["last"] = row
        if bad:
            raise FloatingPointError(f"training: non-finite loss(es) {bad} at iteration {kw['it']}")
        if progress is not None:
            r = row["mean_reward"]
            progress.update(bar["id"], advance=1, reward="-" if r is None else f"{r:.2f}",
                            sps=f"{row['fps']:.0f}")

    logger.log = log
    return state, (metrics, text)


def _drop_unsaved_metrics(run_dir: Path, start_it: int) -> None:
    """Before a resume at ``start_it``: metrics lines of iterations ≥ ``start_it`` (logged by a
    run that died after its last checkpoint) move to ``metrics.discarded.jsonl``."""
    path = run_dir / "metrics.jsonl"
    if not path.exists():
        return
    keep, drop = [], []
    for line in path.read_text().splitlines():
        try:
            it = int(json.loads(line)["iteration"])
        except (json.JSONDecodeError, KeyError, TypeError, ValueError):
            drop.append(line)
            continue
        (keep if it < start_it else drop).append(line)
    if drop:
        with open(run_dir / "metrics.discarded.jsonl", "a") as fh:
            fh.write("\n".join(drop) + "\n")
            fh.flush()
            os.fsync(fh.fileno())
        atomic_write_text(path, "".join(x + "\n" for x in keep))


def train(cfg: RunConfig, out: str | os.PathLike = "runs", run_dir=None, resume=None, console=None,
          iterations: int | None = None) -> dict:
    """Train (or continue) a run; returns ``{"run_dir", "iteration", "env_steps", "last": metrics row}``.

    ``resume``: a run directory; its ``run.yaml`` replaces ``cfg`` except ``iterations``
    (``iterations`` or ``cfg.iterations`` more are run), ``device`` and ``backend``. Otherwise the run goes to
    ``run_dir`` or ``<out>/<task>/<cfg.name>``, which must not already hold checkpoints."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    if resume is not None:
        run_dir = Path(resume)
        if not (run_dir / "run.yaml").exists():
            raise ValueError(f"resume: expected a run directory with run.yaml, got {run_dir}")
        saved = RunConfig.load(run_dir / "run.yaml")
        saved.device = cfg.device
        saved.backend = cfg.backend
        cfg = saved
        ckpt = latest_checkpoint(run_dir)
    else:
        cfg.validate()
        run_dir = Path(run_dir) if run_dir is not None else Path(out) / Path(cfg.task.split(":")[-1]) / cfg.name
        if checkpoints(run_dir):
            raise RunExistsError(f"run directory {run_dir} already holds checkpoints: pass --resume {run_dir} to "
                                 f"continue it, or choose another --out / --seed")
        ckpt = None
    n_iter = int(iterations if iterations is not None else cfg.iterations)
    if n_iter < 1:
        raise ValueError(f"iterations: expected >= 1, got {n_iter}")
    device = resolve_device(cfg.device)
    rank = int(os.environ.get("RANK", "0"))
    torch.set_num_threads(int(cfg.torch_threads))
    run_dir.mkdir(parents=True, exist_ok=True)

    start_it, env_steps0, wall_s0 = 0, 0, 0.0
    if ckpt is not None:
        meta = torch.load(ckpt, map_location="cpu", weights_only=False)
        start_it, env_steps0, wall_s0 = int(meta["iter"]) + 1, int(meta.get("env_steps", 0)), float(meta.get("wall_s", 0))
        del meta
        if rank == 0:
            _drop_unsaved_metrics(run_dir, start_it)
    torch.manual_seed(cfg.seed * 1000003 + start_it + rank)
    env = make_env(cfg, seed_offset=rank + 7919 * start_it, backend=cfg.backend)
    if rank == 0:
        if ckpt is None:
            cfg.save(run_dir / "run.yaml")
        base_env(env).cfg.save(run_dir / "task.yaml")
    runner = build_runner(cfg, env, str(run_dir), device)

    runner.add_git_repo_to_log(copskin.__file__)  # git/<repo>.diff: the code state of the run
    if ckpt is not None:
        runner.load(str(ckpt), map_location=device)
        runner.current_learning_iteration = start_it
    else:
        initialize(runner, cfg, device)
    warmup = cfg.algorithm == "ppo" and start_it < cfg.critic_warmup
    if warmup:
        freeze_actor(runner.alg, True)

    progress = None
    if rank == 0 and console is not False:
        if console is None:
            from rich.console import Console

            console = Console(file=sys.stdout)
        progress = Progress(TextColumn(f"train {cfg.task.split(':')[-1]} {cfg.name}"), BarColumn(),
                            MofNCompleteColumn(), TextColumn("reward {task.fields[reward]}"),
                            TextColumn("{task.fields[sps]} steps/s"), TimeRemainingColumn(),
                            console=console, transient=False)
    wall0 = time.time()
    bar: dict = {"id": None}
    state, files = _instrument(runner, run_dir, progress, bar, wall0, env_steps0, wall_s0, cfg=cfg,
                               stage=cfg.stage or None)
    try:
        with progress if progress is not None else contextlib.nullcontext():
            if progress is not None:
                bar["id"] = progress.add_task("train", total=n_iter, reward="-", sps="-")
            with contextlib.redirect_stdout(io.StringIO()):
                runner.learn(n_iter)
    finally:
        for f in files:
            f.close()
    last = state["last"]
    if rank == 0:
        atomic_write_text(run_dir / "status.json", json.dumps(
            {"iteration": runner.current_learning_iteration, "env_steps": int(runner.logger.tot_timesteps),
             "wall_s": float(runner.logger.tot_time), "last": last}, indent=1))
    return {"run_dir": run_dir, "iteration": runner.current_learning_iteration,
            "env_steps": int(runner.logger.tot_timesteps), "last": last, "config": cfg}


def load_policy(run_dir, checkpoint: str | os.PathLike | None = None, num_envs: int = 1, device: str = "cpu",
                env=None, **env_overrides):
    """``(cfg, env, runner, policy)`` for a run's checkpoint (newest by default): ``env`` or one
    built with ``num_envs`` and ``env_overrides``; ``policy`` is rsl-rl's inference actor
    (deterministic output, ``policy.reset(dones)``, ``policy.get_hidden_state()``). The env's
    physics is the CPU ``batch`` backend unless ``env_overrides`` name one (:func:`make_env`)."""
    run_dir = Path(run_dir)
    if not (run_dir / "run.yaml").exists():
        raise ValueError(f"run directory: expected run.yaml in {run_dir}")
    cfg = RunConfig.load(run_dir / "run.yaml")
    ckpt = Path(checkpoint) if checkpoint is not None else latest_checkpoint(run_dir)
    if env is None:
        env = make_env(cfg, num_envs=num_envs, **env_overrides)
    runner = build_runner(cfg, env, None, device)
    # inference needs no optimizer state: a shipped checkpoint has none (copskin.rl.ship)
    load_cfg = {"student": True, "teacher": True} if cfg.algorithm == "distillation" else {"actor": True, "critic": True}
    runner.load(str(ckpt), load_cfg=load_cfg, map_location=device)
    policy = runner.get_inference_policy(device)
    return cfg, env, runner, policy
