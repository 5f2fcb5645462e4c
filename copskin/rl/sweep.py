"""The runs of a sweep, representations × seeds for one task, each an independent ``copskin train``
command (:func:`sweep_commands`), and how far a run got (:func:`done_iterations`); the verb
that runs or prints them is ``copskin sweep`` (:mod:`copskin.cli.sweep`).
"""

from __future__ import annotations

from pathlib import Path

from copskin.tactile.representations import REPRESENTATIONS

from .config import RunConfig
from .runner import checkpoints

__all__ = ["sweep_commands", "done_iterations"]


def sweep_commands(task: str, obs: list[str], seeds: list[int], out: str, extra: list[str]) -> list[tuple[Path, list[str]]]:
    """``[(run_dir, argv), ...]`` of the sweep (argv after ``copskin``)."""
    cmds = []
    arch = extra[extra.index("--arch") + 1] if "--arch" in extra else "gru"
    hist = int(extra[extra.index("--history") + 1]) if "--history" in extra else (5 if arch == "mlp" else 1)
    for o in obs:
        if o not in REPRESENTATIONS:
            raise ValueError(f"sweep --obs: expected names from {REPRESENTATIONS}, got {o!r}")
        for s in seeds:
            name = RunConfig(task=task, obs=o, arch=arch, history=hist, seed=s).name
            run_dir = Path(out) / task.split(":")[-1] / name
            cmds.append((run_dir, ["train", "--task", task, "--obs", o, "--seed", str(s), "--out", out, *extra]))
    return cmds


def done_iterations(run_dir) -> int:
    """Learning iterations a run directory has checkpointed (0 without checkpoints)."""
    cps = checkpoints(run_dir)
    return cps[-1][0] + 1 if cps else 0
