"""``copskin analyze probe|mass RUN [RUN ...]``: what a trained policy learned.

``probe``: linear probing of the policy latent for the ball's x/y position and velocity
(RMSE, r², a rollout figure); ``mass``: PCA clusters of the latent by ball mass and the
silhouette over time; ``collect``: only the latent collection, into one ``.npz`` (``--out``
is then the file, default ``RUN/analysis/latents.npz``). Defaults follow the paper
(:mod:`copskin.analysis.experiments`); outputs go to ``RUN/analysis/``. Several runs (e.g. a
GRU run and its MLP/history variants: the MLP's latent is its last hidden layer) are analysed
one after the other; ``probe`` then also writes the combined table to ``--out`` (default: the
first run's parent directory).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from copskin.errors import (nonnegative_float, nonnegative_int, output_dir, output_file, positive_float, positive_int,
                            user_input)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="action", metavar="ACTION", required=True)
    p = sub.add_parser("probe", help="linear probe of the latent: ball x/y position and velocity (RMSE, r²)")
    p.add_argument("runs", nargs="+", metavar="RUN", help="run directories (run.yaml + model_<k>.pt)")
    p.add_argument("--train", type=positive_int, default=1000, help="training trajectories (default 1000, as the paper)")
    p.add_argument("--test", type=positive_int, default=100, help="test trajectories (default 100)")
    p.add_argument("--seconds", type=positive_float, default=5.0, help="trajectory length in s (default 5)")
    p.add_argument("--critic", action="store_true", help="also probe the critic's recurrent state")
    p.add_argument("--rollout", type=nonnegative_int, default=None, help="test trajectory to plot (default: the longest)")
    _common(p)
    m = sub.add_parser("mass", help="latent clusters by ball mass: PCA scatter and silhouette over time")
    m.add_argument("runs", nargs="+", metavar="RUN", help="run directories (run.yaml + model_<k>.pt)")
    m.add_argument("--masses", type=positive_float, nargs="+", default=[0.05, 0.15, 0.25], help="ball masses in kg")
    m.add_argument("--trajectories", type=positive_int, default=100, help="trajectories per mass (default 100)")
    m.add_argument("--seconds", type=positive_float, default=5.0, help="trajectory length in s (default 5)")
    m.add_argument("--times", type=nonnegative_float, nargs="+", default=[0.5, 1.5, 3.0, 4.5], help="scatter times (s)")
    m.add_argument("--min-alive", type=positive_int, default=5,
                   help="silhouette only at steps where every mass has at least this many alive trajectories")
    _common(m)
    c = sub.add_parser("collect", help="only collect latents of a run into a LatentSet .npz (for your own analysis)")
    c.add_argument("runs", nargs=1, metavar="RUN", help="a run directory (run.yaml + model_<k>.pt)")
    c.add_argument("--trajectories", type=positive_int, default=100, help="trajectories (default 100)")
    c.add_argument("--seconds", type=positive_float, default=5.0, help="trajectory length in s (default 5)")
    c.add_argument("--mass", type=positive_float, default=None, help="fix the ball mass (kg); default: randomized as in training")
    c.add_argument("--critic", action="store_true", help="also record the critic's recurrent state")
    c.add_argument("--seed-offset", type=int, default=None, help="environment seed = run seed + this (default 20000)")
    _common(c)


def _common(p) -> None:
    p.add_argument("--batch", type=positive_int, default=100, help="environments simulated at once (default 100)")
    p.add_argument("--checkpoint", default=None, help="a checkpoint file (single run; default: the newest)")
    p.add_argument("--out", default=None, help="output directory (single run; default RUN/analysis)")
    p.add_argument("--reuse", action="store_true", help="reuse saved latents collected with the same settings")


#: the config fields the validators name -> the flags of this command
_FLAGS = {"ProbeAnalysis train/test": "--train/--test", "ProbeAnalysis rollout": "--rollout",
          "MassAnalysis masses": "--masses", "MassAnalysis trajectories": "--trajectories",
          "MassAnalysis min_alive": "--min-alive", "MassAnalysis times": "--times"}


def run(args) -> int:
    from rich.console import Console

    from copskin.rl.config import check_run_dirs
    from copskin.tactile.geometry import atomic_write_text

    from copskin.analysis.experiments import MassAnalysis, ProbeAnalysis, probe_markdown, run_mass, run_probe

    runs = check_run_dirs(args.runs, checkpoint=args.checkpoint)
    if args.out is not None and args.action == "collect":  # collect: the .npz file itself
        output_file(args.out, "--out")
    elif args.out is not None:
        output_dir(args.out, "--out")
    with user_input("analysis settings", fields=_FLAGS):
        if args.action == "probe":
            ProbeAnalysis(train=args.train, test=args.test, rollout=args.rollout).validate()
        elif args.action == "mass":
            MassAnalysis(masses=tuple(args.masses), trajectories=args.trajectories, times=tuple(args.times),
                         min_alive=args.min_alive).validate()
    console = Console()
    single_out = args.out if len(runs) == 1 else None
    if args.action == "collect":
        from copskin.analysis.collect import COLLECT_SEED_OFFSET, CollectConfig, collect_latents

        cc = CollectConfig(args.trajectories, args.seconds, args.batch,
                           COLLECT_SEED_OFFSET if args.seed_offset is None else args.seed_offset,
                           {} if args.mass is None else {"ball_mass": (args.mass, args.mass)}, args.critic,
                           args.checkpoint)
        ds = collect_latents(runs[0], cc, console=console)
        path = ds.save(Path(args.out) if args.out else runs[0] / "analysis" / "latents.npz")
        console.print(f"{ds.num_trajectories} trajectories × {ds.latents.shape[1]} steps, latent "
                      f"{ds.meta['latent']} ({ds.latents.shape[-1]}-D), {int(ds.alive.sum())} alive steps, "
                      f"{ds.variables['fell'].mean():.0%} fell → {path}")
        return 0
    if args.action == "probe":
        results = []
        for r in runs:
            cfg = ProbeAnalysis(train=args.train, test=args.test, seconds=args.seconds, batch=args.batch,
                                checkpoint=args.checkpoint, critic=args.critic, rollout=args.rollout, reuse=args.reuse)
            res = run_probe(r, cfg, out=single_out, console=console)
            results.append(res)
            console.print(f"  wrote {Path(res['files']['probe.json']).parent}/probe.{{json,md,png}}")
        md = probe_markdown(results)
        console.print(md)
        if len(runs) > 1:
            out = Path(args.out) if args.out else runs[0].parent
            atomic_write_text(out / "analysis_probe.md", md)
            console.print(f"  combined table: {out / 'analysis_probe.md'}")
        return 0
    for r in runs:
        cfg = MassAnalysis(masses=tuple(args.masses), trajectories=args.trajectories, seconds=args.seconds,
                           batch=args.batch, times=tuple(args.times), checkpoint=args.checkpoint, reuse=args.reuse,
                           min_alive=args.min_alive)
        res = run_mass(r, cfg, out=single_out, console=console)
        at = ", ".join(f"t={t} s: {'–' if v is None or v != v else f'{v:.2f}'}" for t, v in res["silhouette_at"].items())
        console.print(f"{r.name}: silhouette of the mass grouping {at}; "
                      f"mean over time {res['silhouette_mean'] if res['silhouette_mean'] is None else round(res['silhouette_mean'], 3)}")
        console.print(f"  wrote {Path(res['files']['mass.json']).parent}/mass.{{json,png}}")
    return 0
