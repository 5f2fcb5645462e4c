"""Summarize the emulator-world evaluations of the shipped balance policies (docs/results.md).

Reads ``policies/balance/<rep>/eval/world_*.json`` (written by ``copskin eval DIR --world
emulator``, see experiments/world_balance.sh) and prints one markdown table: per representation
the simulator's overall time-to-fall (all its trials, and the paired trials), and for every
world variant found the emulator's overall time-to-fall and the ratio emulator / simulator
(paired). Usage: ``python experiments/summarize_world.py [--reps cop taxel bin]``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

VARIANTS = [  # file stem -> column label, in the order the table shows them
    ("world_real", "real, calibrated"),
    ("world_real_nominal", "real, no calibration"),
    ("world_real_skin", "real, hw-check file"),
    ("world_real_oracle", "real, oracle contact"),
    ("world_ideal", "ideal (no gap)"),
    ("world_ideal_oracle", "ideal, oracle contact"),
]


def overall(rows):
    r = next(r for r in rows if r["condition"] == "overall")
    return r["time_to_fall_mean"], r["time_to_fall_std"], r["trials"]


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--reps", nargs="+", default=["cop", "taxel", "bin"])
    p.add_argument("--root", default="policies/balance")
    a = p.parse_args(argv)
    found = [(stem, label) for stem, label in VARIANTS
             if any((Path(a.root) / r / "eval" / f"{stem}.json").is_file() for r in a.reps)]
    head = ["rep", "simulator, 10 trials/ball", "simulator, paired"] + [lab for _, lab in found]
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for rep in a.reps:
        d = Path(a.root) / rep / "eval"
        cells, paired = [], None
        for stem, _ in found:
            f = d / f"{stem}.json"
            if not f.is_file():
                cells.append("–")
                continue
            res = json.loads(f.read_text())
            m, s, n = overall(res["rows"])
            pm, ps, pn = overall(res["sim"]["paired_rows"])
            if paired is None:
                paired = (pm, ps, pn, overall(res["sim"]["rows"]))
            cells.append(f"{m:.2f} ± {s:.2f} ({m / pm:.2f})")
        if paired is None:
            continue
        pm, ps, pn, (am, as_, an) = paired
        print(f"| {rep} | {am:.2f} ± {as_:.2f} (n={an}) | {pm:.2f} ± {ps:.2f} (n={pn}) | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
