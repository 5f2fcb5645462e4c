"""``copskin train``: one PPO training run (:func:`copskin.rl.runner.train`; see :mod:`copskin.rl.runner`
for the run directory, :func:`copskin.rl.recipe.teacher_student` for ``--recipe teacher-student``).

Examples::

    copskin train --task balance --obs cop --arch gru --seed 0                 # CPU preset
    copskin train --task insertion --obs vec --arch mlp --history 5 --seed 1 --preset gpu --device cuda
    copskin train --task balance --preset gpu --device cuda --backend warp       # physics on the GPU
    copskin train --resume runs/balance/cop-gru-s0 --iterations 200            # continue
    copskin train --task balance --obs cop --recipe teacher-student            # teacher -> student
    copskin train --task insertion --recipe teacher-student --backend warp --device cuda   # on a GPU
    torchrun --nproc_per_node 4 -m copskin train --task balance --preset gpu --device cuda --seed 0
    torchrun --nproc_per_node 2 -m copskin train --task balance --device cpu --seed 0    # CPU ranks, gloo

Under ``torchrun`` (``WORLD_SIZE > 1``) each process trains on ``cuda:LOCAL_RANK`` with its own
``--num-envs`` environments (seeded ``seed + RANK``); rsl-rl averages the gradients.
"""

from __future__ import annotations

import os
from types import SimpleNamespace

from copskin import tasks
from copskin.cli._args import key_values
from copskin.errors import UsageError, output_dir, positive_int, run_dir, user_input
from copskin.rl.config import ARCHS, PRESETS, RunConfig, preset, set_dotted
from copskin.rl.recipe import RecipeConfig, teacher_student
from copskin.rl.runner import RunExistsError, resolve_device, task_name, train
from copskin.sim.backend import BACKENDS
from copskin.sim.warp_backend import require_warp, warp_cuda_available
from copskin.tactile.representations import REPRESENTATIONS

__all__ = ["add_arguments", "run", "config_from_args", "check_backend", "check_task"]


def add_arguments(p) -> None:
    p.add_argument("--task", default="balance",
                   help="balance | insertion | package.module:Class (a Task subclass)")
    p.add_argument("--obs", default="cop", choices=REPRESENTATIONS, help="contact representation")
    p.add_argument("--arch", default="gru", choices=ARCHS, help="gru (paper) or mlp on stacked observations")
    p.add_argument("--history", type=positive_int, default=None, help="stacked observations for --arch mlp (3, 5, 10, 20)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--num-envs", type=positive_int, default=None, help="parallel environments (preset: cpu 128, gpu 4096)")
    p.add_argument("--iterations", type=positive_int, default=None, help="learning iterations (of this invocation)")
    p.add_argument("--steps-per-env", type=positive_int, default=None, help="override the task's steps per iteration")
    p.add_argument("--device", default=None, help="cpu | cuda | cuda:K (torch device of the learner)")
    p.add_argument("--preset", default="cpu", choices=PRESETS)
    p.add_argument("--backend", default=None, choices=BACKENDS,
                   help="physics: batch (mujoco.batch, CPU threads) or warp (MuJoCo Warp on the GPU, copskin[warp]); "
                        "default batch, or warp for --preset gpu when Warp sees a CUDA device")
    p.add_argument("--save-interval", type=positive_int, default=None)
    p.add_argument("--nthread", type=positive_int, default=None, help="MuJoCo threads")
    p.add_argument("--torch-threads", type=positive_int, default=None)
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="task config override (YAML value), e.g. --set ball=train --set episode_s=5")
    p.add_argument("--rl", action="append", default=[], metavar="KEY=VALUE",
                   help="run config override, dotted (YAML value), e.g. --rl ppo.learning_rate=3e-4 "
                        "--rl actor.init_std=0.5")
    p.add_argument("--out", default="runs", help="runs root: <out>/<task>/<obs>-<arch>-s<seed>")
    p.add_argument("--run-dir", default=None, help="explicit run directory")
    p.add_argument("--resume", default=None, metavar="RUN", help="continue a run directory")
    p.add_argument("--recipe", default="paper", choices=("paper", "teacher-student"),
                   help="paper: plain asymmetric PPO from scratch; teacher-student: PPO "
                        "teacher on delayed true state -> distilled GRU student -> PPO fine-tuning "
                        "(copskin.rl.recipe; rerun the same command to resume)")
    p.add_argument("--recipe-set", action="append", default=[], metavar="KEY=VALUE",
                   help="teacher-student budgets, e.g. --recipe-set distill_iterations=200 (RecipeConfig fields)")


def check_task(task: str) -> None:
    """``--task``: a registered task or an importable ``package.module:Class``, else a :class:`UsageError`."""
    if ":" not in task and task not in tasks.TASKS:
        raise UsageError(f"--task {task!r}: expected one of {sorted(tasks.TASKS)} or package.module:Class "
                         f"(a Task subclass)")
    with user_input(f"--task {task}", (ValueError, ModuleNotFoundError)):
        tasks.task_class(task_name(task))


def config_from_args(args):
    """The :class:`~copskin.rl.config.RunConfig` of ``copskin train`` arguments (no resume), its
    task's config checked too; a bad value raises :class:`~copskin.errors.UsageError` naming
    the argument."""
    check_task(args.task)
    if args.arch == "gru" and args.history not in (None, 1):
        raise UsageError(f"--history {args.history}: --arch gru keeps its own memory (history 1); stacked "
                         f"observations are for --arch mlp")
    if args.device is not None and not (args.device == "cpu" or args.device.startswith("cuda")):
        raise UsageError(f"--device {args.device!r}: expected cpu, cuda or cuda:K")
    over = {}
    for k, attr in (("num_envs", "num_envs"), ("iterations", "iterations"), ("num_steps_per_env", "steps_per_env"),
                    ("save_interval", "save_interval"), ("nthread", "nthread"), ("torch_threads", "torch_threads"),
                    ("device", "device"), ("backend", "backend")):
        v = getattr(args, attr, None)
        if v is not None:
            over[k] = v
    task_over = key_values(args.set, "--set")
    rl = key_values(getattr(args, "rl", []), "--rl")
    cfg = preset(args.preset, task=args.task, obs=args.obs, arch=args.arch, history=args.history, seed=args.seed,
                 task_overrides=task_over, **over)
    for k, v in rl.items():
        with user_input(f"--rl {k}"):
            set_dotted(cfg, k, v)
    with user_input("--rl" if rl else "train arguments"):
        cfg.validate()
    with user_input("--set" if task_over else "train arguments"):  # the task's own config: overrides, values
        tasks.make_config(cfg.task, num_envs=cfg.num_envs, obs=cfg.obs, seed=cfg.seed, nthread=cfg.nthread,
                          **cfg.task_overrides)
    with user_input("--device"):
        resolve_device(cfg.device)
    check_backend(cfg)
    return cfg


def check_backend(cfg) -> None:
    """``backend="warp"`` needs MuJoCo Warp and (unless ``--set warp_device=cpu``) a CUDA device
    seen by Warp and by torch: a one-line :class:`UsageError` otherwise, before any work."""
    if cfg.backend != "warp":
        return

    with user_input("--backend warp", (ImportError,)):
        require_warp()
    if str(cfg.task_overrides.get("warp_device", "")) == "cpu":
        return
    import torch

    if not warp_cuda_available():
        raise UsageError("--backend warp: Warp finds no CUDA device (no GPU or no driver); use --backend batch, "
                         "or --set warp_device=cpu for a slow test on Warp's CPU device")
    if not torch.cuda.is_available():
        raise UsageError(f"--backend warp: this torch ({torch.__version__}) has no CUDA; install a CUDA build of "
                         f"torch to share Warp's GPU memory")


def _resume_config(args):
    d = run_dir(args.resume, "--resume", need=("run.yaml", "model_*.pt"))
    with user_input(f"--resume {args.resume}"):
        cfg = RunConfig.load(d / "run.yaml")
        if args.device:
            cfg.device = args.device
        if getattr(args, "backend", None):
            cfg.backend = args.backend
        cfg.validate()
    check_backend(cfg)
    return cfg


def run(args) -> int:
    from rich.console import Console

    if getattr(args, "recipe", "paper") == "teacher-student":
        return _run_recipe(args, Console())
    # every argument is checked before train() makes the run directory
    if args.resume:
        cfg = _resume_config(args)
    else:
        cfg = config_from_args(args)
        if args.run_dir:
            output_dir(args.run_dir, "--run-dir")
        else:
            output_dir(args.out, "--out")
    console = Console()
    if args.resume:
        res = train(cfg, resume=args.resume, iterations=args.iterations, console=console)
    else:
        try:
            res = train(cfg, out=args.out, run_dir=args.run_dir, console=console)
        except RunExistsError as exc:  # raised before anything is written
            raise UsageError(f"{'--run-dir' if args.run_dir else '--out/--seed'}: {exc}") from exc
    last = res["last"] or {}
    if int(os.environ.get("RANK", "0")) != 0:  # torchrun: rank 0 reports (the others log nothing)
        return 0
    console.print(f"run {res['run_dir']}: iteration {res['iteration']}, {res['env_steps']} env steps, "
                  f"mean reward {last.get('mean_reward')}")
    return 0


def _run_recipe(args, console) -> int:
    rc = RecipeConfig.for_preset(args.preset)
    with user_input("--recipe-set"):
        for k, v in key_values(args.recipe_set, "--recipe-set").items():
            set_dotted(rc, k, v)
        rc.validate()
    check_task(args.task)
    over = key_values(args.set, "--set")
    # the stages train on --backend/--device/--nthread, else the preset's (cpu: batch physics, a CPU
    # learner, 1 thread; gpu: Warp when it sees a CUDA device, a CUDA learner, 16 threads)
    defaults = preset(args.preset, task=args.task)
    backend, device = args.backend or defaults.backend, args.device or defaults.device
    with user_input("--device"):
        resolve_device(device)
    check_backend(SimpleNamespace(backend=backend, task_overrides=over))
    output_dir(args.out, "--out")
    dirs = teacher_student(args.task, args.obs, seed=args.seed, out=args.out, rc=rc, task_overrides=over,
                           nthread=args.nthread or defaults.nthread, console=console, backend=backend,
                           device=device, preset_name=args.preset)
    for stage, d in dirs.items():
        console.print(f"{stage}: {d}")
    return 0
