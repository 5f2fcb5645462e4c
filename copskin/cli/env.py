"""``copskin env <task>``: run a task for a few seconds, print what happened, optionally film it.

    copskin env balance --video out.mp4            # 4 s, zero actions, environment 0 filmed
    copskin env balance --ball tennis --policy random --seconds 6 --video tennis.mp4
    copskin env insertion --shape hexagon --video peg.mp4
    copskin env insertion --policy policies/insertion/cop --shape square --seconds 10 --video cop.mp4

``--policy zero`` holds the reset pose (all increments 0); ``random`` draws actions
U(−1, 1) from ``--seed``; a directory (a run, or a shipped ``policies/<task>/<obs>/``) runs
that policy's newest checkpoint, deterministically (the Gaussian's mean), on the task and
representation it was trained with (``--obs`` is then ignored); the summary adds the
episodes' success rate when the task reports one. The summary lists every reward term's mean per step, the episodes
that ended (terminated / truncated) and the diverged simulations. The video (MP4 through
imageio-ffmpeg, the ``video`` extra) shows environment 0 at the control rate (20 fps = real
time); a ``.gif`` name writes a GIF, and without an ffmpeg backend the frames go to a PNG
strip next to the requested name. Offscreen rendering needs a GL backend (``MUJOCO_GL=egl``
by default, or ``osmesa``).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from copskin import tasks
from copskin.errors import UsageError, output_file, positive_float, positive_int, user_input
from copskin.sim.render import gl_backend_error
from copskin.tasks.film import camera, render_frames, write_video

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from copskin.tactile.representations import REPRESENTATIONS

    parser.add_argument("task", help="task name (balance, insertion)")
    parser.add_argument("--obs", default="cop", choices=REPRESENTATIONS, help="contact representation (default cop)")
    parser.add_argument("--num-envs", type=positive_int, default=4, help="parallel environments (default 4)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--seconds", type=positive_float, default=4.0, help="simulated time (default 4 s)")
    parser.add_argument("--policy", default="zero", metavar="zero|random|DIR",
                        help="zero, random, or a run / shipped policy directory (default zero)")
    parser.add_argument("--video", type=Path, default=None, metavar="FILE",
                        help="film environment 0 (.mp4, or .gif)")
    parser.add_argument("--size", type=positive_int, nargs=2, default=(640, 480), metavar=("W", "H"))
    parser.add_argument("--ball", default=None, help="balance: train or an evaluation ball")
    parser.add_argument("--shape", default=None, help="insertion: peg shape")
    parser.add_argument("--init", default=None, help="insertion: nominal or ood")


def run(args) -> int:
    os.environ.setdefault("MUJOCO_GL", "egl")
    import torch
    from rich.console import Console
    from rich.table import Table

    if args.task not in tasks.TASKS:
        raise UsageError(f"TASK {args.task!r}: expected one of {sorted(tasks.TASKS)}")
    if args.video is not None:
        output_file(args.video, "--video")
        err = gl_backend_error()
        if err is not None:
            raise UsageError(f"--video: {err}")
    overrides = {k: getattr(args, k) for k in ("ball", "shape", "init") if getattr(args, k) is not None}
    flags = " / ".join(f"--{k}" for k in overrides) or "TASK"
    with user_input(flags):  # an option of another task, or a value the task does not know
        cfg = tasks.make_config(args.task, num_envs=args.num_envs, obs=args.obs, seed=args.seed, **overrides)
    console = Console()
    torch.set_num_threads(1)
    policy, venv = None, None
    if args.policy not in ("zero", "random"):
        from copskin.rl.runner import base_env, load_policy

        pdir = Path(args.policy)
        if not (pdir / "run.yaml").exists():
            raise UsageError(f"--policy {args.policy!r}: expected zero, random, or a directory with run.yaml "
                             "(a run or a shipped policies/<task>/<obs>/)")
        with user_input("--policy"):
            # the environment's seed: the run's seed + --seed
            run_cfg, venv, _, policy = load_policy(pdir, num_envs=args.num_envs, seed_offset=args.seed, **overrides)
        if run_cfg.task.split(":")[-1] != args.task and run_cfg.task != args.task:
            raise UsageError(f"--policy {args.policy!r}: trained on task {run_cfg.task!r}, not {args.task!r}")
        task = base_env(venv)
        policy.reset()
    else:
        task = tasks.task_class(args.task)(cfg)
    steps = max(1, int(round(args.seconds / task.control_dt)))
    gen = torch.Generator().manual_seed(args.seed)
    frames, renderer, cam = [], None, None
    if args.video is not None:
        import mujoco

        m = task.model
        m.vis.global_.offwidth = max(int(args.size[0]), m.vis.global_.offwidth)
        m.vis.global_.offheight = max(int(args.size[1]), m.vis.global_.offheight)
        m.vis.headlight.ambient[:] = (0.4, 0.4, 0.4)
        m.vis.headlight.diffuse[:] = (0.8, 0.8, 0.8)
        renderer = mujoco.Renderer(m, int(args.size[1]), int(args.size[0]))
        cam = camera(task)
        frames.append(render_frames(task, renderer, cam))
    sums: dict[str, float] = {}
    ended = truncated = 0
    successes = []
    obs = venv.get_observations() if venv is not None else None
    with torch.inference_mode():  # the policy's recurrent state is an inference tensor
        for _ in range(steps):
            if policy is not None:
                act = policy(obs)
                obs, rew, dones, extras = venv.step(act)
                policy.reset(dones)
            else:
                if args.policy == "zero":
                    act = torch.zeros(task.num_envs, task.num_actions)
                else:
                    act = torch.rand(task.num_envs, task.num_actions, generator=gen) * 2 - 1
                _, rew, dones, extras = task.step(act)
            done_ids = dones.bool().nonzero().flatten()
            if len(done_ids) and isinstance(getattr(task, "last_success", None), torch.Tensor):
                successes += task.last_success[done_ids].tolist()
            for k, v in extras["log"].items():
                if k.startswith("/reward/"):
                    sums[k[8:]] = sums.get(k[8:], 0.0) + v / steps
            ended += int(extras["terminated"].sum())
            truncated += int(extras["time_outs"].sum())
            if renderer is not None:
                frames.append(render_frames(task, renderer, cam))
    table = Table(title=f"{args.task}: {args.num_envs} envs × {steps} steps ({args.policy} policy, obs {task.cfg.obs})")
    table.add_column("reward term")
    table.add_column("mean per step", justify="right")
    for k, v in sums.items():
        table.add_row(k, f"{v:+.4f}")
    console.print(table)
    console.print(f"episodes terminated {ended}, truncated {truncated}, diverged {task.diverged_total}; "
                  f"observation dims {task.obs_dims}")
    if successes:
        console.print(f"episodes ended with success: {sum(successes)} of {len(successes)}")
    if renderer is not None:
        renderer.close()
        out = write_video(frames, args.video, fps=1.0 / task.control_dt)
        console.print(f"wrote {out} ({len(frames)} frames, {1.0 / task.control_dt:.0f} fps)")
    return 0
