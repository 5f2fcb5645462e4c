"""The paired sign test (copskin.rl.paired) of world evaluations against their simulator ones,
from the kept JSONs (docs/world.md, issue 18): for results written before `copskin eval --world`
tabled the test itself.

    python experiments/world_paired.py LABEL SIM_RESULTS_JSON WORLD_JSON [LABEL SIM WORLD ...]

SIM_RESULTS_JSON: the simulator evaluation (`copskin eval`, its eval/results.json) the world
run was compared with; WORLD_JSON: `copskin eval --world emulator`'s world_*.json. Prints one
row per label and world group: the paired trials, those the world did better / worse on, p.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from copskin.rl.paired import paired_rows


def main(argv: list[str]) -> int:
    if not argv or len(argv) % 3:
        print(__doc__, file=sys.stderr)
        return 2
    print("| Representation | group | paired trials | world better | world worse | p (exact, two-sided) |")
    print("|---|---|---|---|---|---|")
    for i in range(0, len(argv), 3):
        label, sim_path, world_path = argv[i], Path(argv[i + 1]), Path(argv[i + 2])
        sim, world = json.loads(sim_path.read_text()), json.loads(world_path.read_text())
        per = world["trials"]
        rows = paired_rows(world["kind"], {c: sim["trials"][c] for c in per}, per, world["groups"])
        for r in rows:
            if r["condition"].endswith("overall"):
                print(f"| {label} | {r['group']} | {r['pairs']} | {r['b_better']} | {r['a_better']} | {r['p']:.3f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
