"""Summarize the emulator-world evaluations of the shipped balance policies (docs/results.md).

Reads ``policies/balance/<rep>/eval/world_*.json`` (written by ``copskin eval DIR --world
emulator``, see experiments/world_balance.sh) and prints one markdown table: per representation
and world variant found, the simulator's overall time-to-fall (all its trials, and the
paired trials), the emulator's overall time-to-fall and the ratio emulator / simulator
(paired). Usage: ``python experiments/summarize_world.py [--reps cop taxel bin]``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

VARIANTS = [  # file stem -> row label, in the order the table shows them
    ("world_real", "real.yaml, true calibration"),
    ("world_real_skin", "real.yaml, hw-check file"),
    ("world_real_nominal", "real.yaml, no calibration"),
    ("world_real_oracle", "real.yaml, oracle contact"),
    ("world_ideal", "ideal.yaml"),
    ("world_ideal_oracle", "ideal.yaml, oracle contact"),
    ("world_real_surface", "real.yaml, true calibration, surface normal only"),
    ("world_real_refined_surface", "real.yaml, true calibration, aligned CoP"),
    ("world_real_skin_refined_surface", "real.yaml, hw-check file, aligned CoP"),
    ("world_real_nominal_refined_surface", "real.yaml, no calibration, aligned CoP"),
    ("world_real_mapping_refined_surface", "real.yaml with the simulator's response (mapping, normal only), aligned CoP"),
    ("world_real_quiet_refined_surface", "real.yaml without noise, dead taxels, sensor latency and jitter, aligned CoP"),
    ("world_ideal_refined_surface", "ideal.yaml, aligned CoP"),
]


def overall(rows):
    r = next(r for r in rows if r["condition"] == "overall")
    return r["time_to_fall_mean"], r["time_to_fall_std"], r["trials"]


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--reps", nargs="+", default=["cop", "taxel", "bin"])
    p.add_argument("--root", default="policies/balance")
    a = p.parse_args(argv)
    print("| rep | world | simulator, all trials | simulator, paired | emulator | emulator / simulator (paired) |")
    print("|---|---|---|---|---|---|")
    for rep in a.reps:
        d = Path(a.root) / rep / "eval"
        for stem, label in VARIANTS:
            f = d / f"{stem}.json"
            if not f.is_file():
                continue
            res = json.loads(f.read_text())
            m, s, n = overall(res["rows"])
            pm, ps, pn = overall(res["sim"]["paired_rows"])
            am, as_, an = overall(res["sim"]["rows"])
            print(f"| {rep} | {label} | {am:.2f} ± {as_:.2f} (n={an}) | {pm:.2f} ± {ps:.2f} (n={pn}) | "
                  f"{m:.2f} ± {s:.2f} (n={n}) | {m / pm:.2f} |")

if __name__ == "__main__":
    main()
