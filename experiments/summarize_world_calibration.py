"""Paired comparison of world evaluations of one policy under different skin calibrations
(docs/world.md, "The bring-up's calibrations through an evaluation").

Each ``LABEL=JSON`` is a ``copskin eval POLICY --world emulator`` output of the same policy, trials
and world, differing only in ``--world-calibration``; the first is the reference the others are
paired against, trial by trial (the same condition and trial index start from the same simulator
state), over the reference's conditions (another file may hold more, e.g. all three insertion
groups). Prints one markdown table:

* insertion (``kind: success``): per group the success rate, its trials and the successful
  trials' mean completion time, and against the
  reference the trials that succeed only here / only in the reference, with the two-sided exact
  sign-test p of that split, and how many trials end identically (same outcome, same time);
* balancing (``kind: time_to_fall``): the overall time-to-fall mean ± std, and against the
  reference the mean paired difference, trials longer / shorter, and the sign-test p.

    python experiments/summarize_world_calibration.py nominal=A.json hw-check=B.json ... [--by-condition]
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path


def sign_test_p(a: int, b: int) -> float:
    """Two-sided exact binomial test of ``a`` against ``b`` discordant pairs (p = 1/2)."""
    n, k = a + b, min(a, b)
    if n == 0:
        return 1.0
    return min(1.0, 2 * sum(math.comb(n, i) for i in range(k + 1)) / 2 ** n)


def _load(spec: str) -> tuple[str, dict]:
    label, sep, path = spec.partition("=")
    if not sep or not label or not path:
        raise SystemExit(f"{spec!r}: expected LABEL=JSON")
    p = Path(path)
    if not p.is_file():
        raise SystemExit(f"{spec!r}: {path}: no such file")
    return label, json.loads(p.read_text())


def _trials(res: dict, conds) -> list[tuple]:
    """Per trial of ``conds``: (condition, index, success or time-to-fall, end time)."""
    out = []
    for c in conds:
        t = res["trials"][c]
        vals = t["success"] if res["kind"] == "success" else t["time_s"]
        out += [(c, j, v, e) for j, (v, e) in enumerate(zip(vals, t["time_s"]))]
    return out


def _check_paired(ref: dict, res: dict, label: str) -> None:
    for k in ("policy", "kind", "world_name", "trials_per_condition", "cop_method", "cop_normal", "observation"):
        if ref.get(k) != res.get(k):
            raise SystemExit(f"{label}: {k} {res.get(k)!r} differs from the reference's {ref.get(k)!r}: not paired")
    missing = set(ref["trials"]) - set(res["trials"])
    if missing:
        raise SystemExit(f"{label}: lacks the reference's conditions {sorted(missing)}: not paired")
    for c in ref["trials"]:
        if len(res["trials"][c]["time_s"]) != len(ref["trials"][c]["time_s"]):
            raise SystemExit(f"{label}: {c}: another number of trials than the reference's: not paired")


def table(specs: list[str], by_condition: bool = False) -> str:
    rows = [_load(s) for s in specs]
    (ref_label, ref), others = rows[0], rows[1:]
    for label, res in others:
        _check_paired(ref, res, label)
    groups: dict[str, list[str]] = {}
    for c in ref["trials"]:
        groups.setdefault(ref["groups"].get(c, "all"), []).append(c)
    if by_condition:
        groups = {f"{g}: {c}": [c] for g, cs in groups.items() for c in cs}
    kind = ref["kind"]
    lines = [f"| calibration | {'group' if not by_condition else 'condition'} | "
             + ("success rate | only here / only in " if kind == "success" else "time-to-fall (s) | longer / shorter than ")
             + f"{ref_label} | sign test p | identical trials |", "|---|---|---|---|---|---|"]
    for label, res in rows:
        for g, conds in groups.items():
            here, base = _trials(res, conds), _trials(ref, conds)
            same = sum(1 for a, b in zip(here, base) if a[2:] == b[2:] or (a[2] == b[2] and math.isclose(a[3], b[3])))
            if kind == "success":
                rate = sum(bool(t[2]) for t in here) / len(here)
                up = sum(1 for a, b in zip(here, base) if a[2] and not b[2])
                down = sum(1 for a, b in zip(here, base) if b[2] and not a[2])
                done = [t[3] for t in here if t[2]]
                val = f"{rate:.2f} (n={len(here)}" + (f"; {sum(done) / len(done):.2f} s" if done else "") + ")"
            else:
                v = [t[2] for t in here]
                m = sum(v) / len(v)
                sd = math.sqrt(sum((x - m) ** 2 for x in v) / len(v))  # population std, as the eval's rows
                d = [a[2] - b[2] for a, b in zip(here, base)]
                up, down = sum(x > 1e-9 for x in d), sum(x < -1e-9 for x in d)
                val = f"{m:.2f} ± {sd:.2f} (n={len(v)}; paired Δ {sum(d) / len(d):+.2f})"
            ref_row = label == ref_label
            lines.append(f"| {label} | {g} | {val} | {'–' if ref_row else f'{up} / {down}'} | "
                         f"{'–' if ref_row else f'{sign_test_p(up, down):.2f}'} | {same} / {len(here)} |")
    return "\n".join(lines)


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("rows", nargs="+", metavar="LABEL=JSON", help="world evaluations; the first is the reference")
    p.add_argument("--by-condition", action="store_true", help="one line per condition (shape, ball), not per group")
    args = p.parse_args(argv)
    print(table(args.rows, args.by_condition))


if __name__ == "__main__":
    main()
