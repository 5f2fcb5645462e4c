"""Summarize the emulator-world evaluations of the shipped insertion policies (docs/world.md).

Reads ``<root>/<rep>/world_<stem>.json`` under every root given (written by ``copskin eval
policies/insertion/<rep> --world emulator --out <root>/<rep>``, experiments/world_insertion.sh)
and prints one markdown table: per representation and protocol group (nominal, OOD init, 40 %
masked) the simulator's success rate (all its trials, and the paired trials), the emulator's,
and the ratio emulator / simulator (paired). A group found in several files of the same stem
is taken from the first root that has it.

    python experiments/summarize_world_insertion.py [--roots experiments/results/world/insertion ...]
        [--reps cop vec bin base] [--stem real_refined_surface]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

GROUPS = {"nominal": "overall", "ood": "ood overall", "masked": "masked overall"}


def group_rows(res: dict) -> dict:
    """``{group: (emulator row, simulator row over all trials, simulator paired row)}`` of one
    world evaluation's JSON, for the groups it ran."""
    def by(rows):
        return {r["condition"]: r for r in rows}

    world, sim = by(res["rows"]), by((res.get("sim") or {}).get("rows", []))
    paired = by((res.get("sim") or {}).get("paired_rows", []))
    return {g: (world[c], sim.get(c), paired.get(c)) for g, c in GROUPS.items() if c in world}


def cell(row) -> str:
    return "–" if row is None else f"{row['success_rate']:.2f} (n={row['trials']})"


def table(roots, reps, stem: str) -> str:
    lines = ["| representation | group | simulator, all | simulator, paired | emulator | ratio |",
             "|---|---|---|---|---|---|"]
    for rep in reps:
        found: dict = {}
        for root in roots:
            f = Path(root) / rep / f"world_{stem}.json"
            if f.is_file():
                for g, rows in group_rows(json.loads(f.read_text())).items():
                    found.setdefault(g, rows)
        for g in GROUPS:
            if g not in found:
                continue
            w, s_all, s_p = found[g]
            ratio = w["success_rate"] / s_p["success_rate"] if s_p and s_p["success_rate"] > 0 else float("nan")
            lines.append(f"| {rep} | {g} | {cell(s_all)} | {cell(s_p)} | {cell(w)} | "
                         f"{'–' if ratio != ratio else f'{ratio:.2f}'} |")
    return "\n".join(lines)


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--roots", nargs="+", default=["experiments/results/world/insertion"])
    p.add_argument("--reps", nargs="+", default=["cop", "vec", "bin", "base"])
    p.add_argument("--stem", default="real_refined_surface", help="the world file's stem after 'world_'")
    a = p.parse_args(argv)
    print(table(a.roots, a.reps, a.stem))


if __name__ == "__main__":
    main()
