"""The teacher → student training recipe: ``copskin train --recipe teacher-student``.

Plain asymmetric PPO from scratch (the paper's recipe, ``--recipe paper``, the default) learns
ball balancing slowly under the full delays and noise. This recipe runs three stages, each an
ordinary run directory (resumable, evaluable with ``copskin eval``), under ``<out>/<task>/``:

================================  ===========================================================
``teacher-mlp1-s<seed>``          PPO teacher (MLP [256, 128]) on ``obs["teacher"]`` (true
                                  state delayed like the touch, :mod:`copskin.tasks.base`),
                                  curriculum 0 → 1 over delays/noise/randomization
``<obs>-gru-s<seed>-distill``     rsl-rl ``DistillationRunner``: the representation's GRU
                                  student (the paper's network) imitates the teacher by DAgger
                                  (teacher actions executed with a probability falling 1 → 0
                                  over ``mix_updates``, labels clipped to the action bounds:
                                  :mod:`copskin.rl.distillation`)
``<obs>-gru-s<seed>-ts``          PPO fine-tuning of the student with the asymmetric critic
                                  (critic warm-up with the actor frozen), full task
================================  ===========================================================

``preset`` (``cpu`` | ``gpu``, :func:`copskin.rl.config.preset`) applies to every stage; the
stages' environment counts come from :meth:`RecipeConfig.for_preset` (``cpu``: 512 / 256 / 128,
the budgets measured on two cores; ``gpu``: 4096 each, the paper's count, same iterations, so
8–32× the env steps — not yet run on CUDA), and ``--recipe-set`` overrides either.

The teacher stage is shared by every representation of a seed (made once). Each stage is
done when its newest checkpoint is at iteration ``iterations − 1`` or later (and then hands
that checkpoint on); an interrupted stage resumes from its newest checkpoint, so the command can be rerun after any interruption. The metrics
of every stage carry ``stage``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

from copskin.io.configs import set_dotted

__all__ = ["RecipeConfig", "RECIPES", "teacher_student", "stage_dirs"]

RECIPES = ("paper", "teacher-student")
#: environments per stage (teacher, distill, fine-tune) for each preset
PRESET_ENVS = {"cpu": (512, 256, 128), "gpu": (4096, 4096, 4096)}


@dataclass
class RecipeConfig:
    """Budgets of the stages (iterations; envs per stage) and their main settings;
    ``finetune_iterations = 0`` stops after the distillation."""

    teacher_iterations: int = 460
    teacher_envs: int = 512
    teacher_ramp: tuple[int, int] = (50, 350)
    distill_iterations: int = 150
    distill_envs: int = 256
    finetune_iterations: int = 0
    finetune_envs: int = 128
    finetune_warmup: int = 20
    finetune_lr: float = 1e-4
    student_std: float = 0.1
    mix_beta: float = 1.0
    mix_updates: int = 50
    #: task overrides for the teacher stage only (e.g. a privileged shaping reward,
    #: ``{"rewards.yaw_alignment.weight": 1.0}``); the students train on the plain task
    teacher_overrides: dict = dataclasses.field(default_factory=dict)
    #: a checkpoint whose actor starts the teacher (its critic is warmed up ``teacher_warmup``
    #: iterations with the actor frozen); empty: from scratch
    teacher_init: str = ""
    teacher_warmup: int = 10
    #: run config overrides for the teacher stage (dotted :class:`~copskin.rl.config.RunConfig`
    #: keys, as ``copskin train --rl``), e.g. ``{"ppo.entropy_coef": 0.0, "init_from_std": 0.4}``
    teacher_rl: dict = dataclasses.field(default_factory=dict)

    @classmethod
    def for_preset(cls, name: str = "cpu", **fields) -> "RecipeConfig":
        """The defaults with preset ``name``'s environment counts (:data:`PRESET_ENVS`);
        ``fields`` set any field."""
        if name not in PRESET_ENVS:
            raise ValueError(f"RecipeConfig preset: expected one of {tuple(PRESET_ENVS)}, got {name!r}")
        t, d, f = PRESET_ENVS[name]
        return cls(**{"teacher_envs": t, "distill_envs": d, "finetune_envs": f, **fields})

    def validate(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, int) and v < 0:
                raise ValueError(f"RecipeConfig {f.name}: expected >= 0, got {v}")
        if not isinstance(self.teacher_overrides, dict):
            raise ValueError(f"RecipeConfig teacher_overrides: expected a mapping of task overrides, got "
                             f"{self.teacher_overrides!r}")
        if not isinstance(self.teacher_rl, dict):
            raise ValueError(f"RecipeConfig teacher_rl: expected a mapping of run config overrides, got "
                             f"{self.teacher_rl!r}")
        if self.teacher_init and not Path(self.teacher_init).is_file():
            raise ValueError(f"RecipeConfig teacher_init: expected a checkpoint file, got {self.teacher_init!r}")
        if self.teacher_iterations < 1 or self.distill_iterations < 1:
            raise ValueError("RecipeConfig teacher_iterations/distill_iterations: expected >= 1")


def stage_dirs(out, task: str, obs: str, seed: int) -> dict[str, Path]:
    root = Path(out) / task
    return {"teacher": root / f"teacher-mlp1-s{seed}",
            "distill": root / f"{obs}-gru-s{seed}-distill", "finetune": root / f"{obs}-gru-s{seed}-ts"}


def _teacher_cfg(task: str, seed: int, rc: RecipeConfig, task_overrides: dict, nthread: int,
                 backend: str = "batch", device: str = "cpu", preset_name: str = "cpu"):
    from .config import preset

    cfg = preset(preset_name, task=task, obs="base", arch="mlp", history=1, seed=seed, num_envs=rc.teacher_envs,
                 save_interval=20, nthread=nthread, task_overrides=dict(task_overrides), backend=backend,
                 device=device)
    cfg.actor_obs = "teacher"
    cfg.actor.hidden_dims = (256, 128)
    cfg.critic.hidden_dims = (256, 128)
    cfg.curriculum.start, cfg.curriculum.end = 0.0, 1.0
    cfg.curriculum.ramp_start, cfg.curriculum.ramp_end = rc.teacher_ramp
    cfg.task_overrides.update(rc.teacher_overrides)
    if rc.teacher_init:
        cfg.init_from, cfg.critic_warmup = str(rc.teacher_init), rc.teacher_warmup
    for k, v in rc.teacher_rl.items():
        try:
            set_dotted(cfg, k, v)
        except (KeyError, AttributeError, TypeError, ValueError) as exc:
            raise ValueError(f"RecipeConfig teacher_rl {k!r}: {exc}") from None
    cfg.validate()
    return cfg


def _run_stage(cfg, run_dir: Path, iterations: int, console) -> Path:
    """Train ``cfg`` in ``run_dir`` to ``iterations`` in all, resuming from its newest
    checkpoint; a stage whose newest checkpoint is at iteration ``iterations − 1`` or later is
    done. Returns the stage's newest checkpoint."""
    from .runner import checkpoints, train

    cps = checkpoints(run_dir)
    if cps and cps[-1][0] < iterations - 1:
        train(cfg, resume=run_dir, iterations=iterations - 1 - cps[-1][0], console=console)
    elif not cps:
        cfg.iterations = iterations
        train(cfg, run_dir=run_dir, console=console)
    cps = checkpoints(run_dir)
    if not cps or cps[-1][0] < iterations - 1:
        raise RuntimeError(f"recipe: stage {run_dir.name} ended before iteration {iterations - 1}")
    return cps[-1][1]


def _newest(run_dir: Path) -> Path | None:
    from .runner import checkpoints

    cps = checkpoints(run_dir) if run_dir.exists() else []
    return cps[-1][1] if cps else None


def teacher_student(task: str, obs: str, seed: int = 0, out="runs", rc: RecipeConfig | None = None,
                    task_overrides: dict | None = None, nthread: int = 1, console=None,
                    stages=("teacher", "distill", "finetune"), backend: str = "batch",
                    device: str = "cpu", preset_name: str = "cpu") -> dict[str, Path]:
    """Run (or continue) the recipe's ``stages`` (module docstring); returns the stage dirs.
    ``backend`` (physics), ``device`` (the learner's torch device) and ``preset_name``
    (:func:`copskin.rl.config.preset`) apply to every stage's training
    (``RunConfig.backend``/``device``/``preset``; ``"warp"``/``"cuda"``/``"gpu"`` on a GPU
    machine). ``rc`` defaults to :meth:`RecipeConfig.for_preset` of ``preset_name``."""
    from .config import preset

    rc = rc or RecipeConfig.for_preset(preset_name)
    rc.validate()
    over = dict(task_overrides or {})
    dirs = stage_dirs(out, task, obs, seed)
    teacher_last = _newest(dirs["teacher"])
    if "teacher" in stages:
        cfg = _teacher_cfg(task, seed, rc, over, nthread, backend=backend, device=device, preset_name=preset_name)
        cfg.stage = "teacher"
        teacher_last = _run_stage(cfg, dirs["teacher"], rc.teacher_iterations, console)
    distill_last = _newest(dirs["distill"])
    if "distill" in stages:
        if teacher_last is None:
            raise ValueError(f"recipe: the distillation needs the teacher stage's checkpoints in {dirs['teacher']}")
        cfg = preset(preset_name, task=task, obs=obs, arch="gru", seed=seed, num_envs=rc.distill_envs, save_interval=10,
                     nthread=nthread, task_overrides=dict(over), backend=backend, device=device)
        from .config import RunConfig

        tcfg = RunConfig.load(dirs["teacher"] / "run.yaml")
        cfg.algorithm, cfg.teacher, cfg.stage = "distillation", str(teacher_last), "distill"
        cfg.teacher_obs, cfg.teacher_model = tcfg.actor_obs, tcfg.actor
        cfg.num_steps_per_env = 32
        cfg.distill.mix_beta, cfg.distill.mix_updates, cfg.distill.label_clip = rc.mix_beta, rc.mix_updates, 1.0
        cfg.actor.init_std = rc.student_std
        distill_last = _run_stage(cfg, dirs["distill"], rc.distill_iterations, console)
    if "finetune" in stages and rc.finetune_iterations > 0:
        if distill_last is None:
            raise ValueError(f"recipe: fine-tuning needs the distillation's checkpoints in {dirs['distill']}")
        cfg = preset(preset_name, task=task, obs=obs, arch="gru", seed=seed, num_envs=rc.finetune_envs, save_interval=20,
                     nthread=nthread, task_overrides=dict(over), backend=backend, device=device)
        cfg.init_from, cfg.critic_warmup, cfg.stage = str(distill_last), rc.finetune_warmup, "finetune"
        cfg.actor.init_std = rc.student_std
        cfg.ppo.learning_rate = rc.finetune_lr
        _run_stage(cfg, dirs["finetune"], rc.finetune_iterations, console)
    return dirs
