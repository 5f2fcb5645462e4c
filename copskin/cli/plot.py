"""``copskin plot RUNS...``: training curves like the paper's training figure.

Mean episode reward (or ``--key``) against environment steps, one curve per representation,
mean ± std over seeds (:func:`copskin.rl.plot.plot_runs`; its module docstring says how
seeds are pooled); writes a PNG (``--out``).
"""

from __future__ import annotations

from pathlib import Path

from copskin.errors import UsageError, output_file
from copskin.rl.config import check_run_dirs
from copskin.rl.plot import group_curves, plot_runs

__all__ = ["add_arguments", "run"]


def add_arguments(p) -> None:
    p.add_argument("runs", nargs="+", metavar="RUN", help="run directories (metrics.jsonl, run.yaml)")
    p.add_argument("--out", default="training_curves.png", help="PNG path")
    p.add_argument("--key", default="mean_reward",
                   help="metrics.jsonl field or episode metric (e.g. mean_episode_length, episode/length_s)")
    p.add_argument("--title", default=None)


def run(args) -> int:
    check_run_dirs(args.runs, need_checkpoint=False, need=("metrics.jsonl",))
    output_file(args.out, "--out")
    if Path(args.out).suffix.lower() != ".png":
        raise UsageError(f"--out {args.out}: expected a .png file name")
    curves = group_curves(args.runs, args.key)
    if not curves:
        raise UsageError(f"--key {args.key}: no RUN has at least two logged values of it (e.g. mean_reward, "
                         f"mean_episode_length, or an episode metric)")
    path = plot_runs(args.runs, args.out, key=args.key, title=args.title)
    print(f"wrote {path}")
    return 0
