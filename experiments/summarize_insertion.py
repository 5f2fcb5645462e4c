"""The tables of docs/results.md (issue 15) from the evaluation JSONs of the insertion experiment.

    python experiments/summarize_insertion.py OUT [--seed 0] [--zero] [--json FILE]
    python experiments/summarize_insertion.py OUT [OUT ...] --seeds 0 1 2 [--suffix distill]
    python experiments/summarize_insertion.py OUT [OUT ...] --plain-suffix m60 m59   # plain PPO's Table 1

Reads ``OUT/insertion/<run>/eval/results.json`` (``copskin eval``, made by
``experiments/insertion_teacher_student.sh``) of the teacher, every distilled student
(``<obs>-gru-s<seed>-distill``), every fine-tuned one (``-ts``) and plain PPO runs
(``<obs>-gru-s<seed>``, the paper's recipe), and prints the paper's Table 1 layout: success
rate per shape and overall for nominal, OOD init, 40 % masked and the unmasked round trip,
then the completion time (s, successful trials, mean ± std). ``--zero`` adds zero action on
the same protocol (the evaluation's seeds and cap), computed here.

``--seeds``: the across-seed table instead — per representation, the stage ``--suffix``
(``distill``, ``ts``, or empty for plain PPO) of each seed, read from the first ``OUT`` that
holds it: the four group rates per seed, then their mean ± std over the seeds found (sample
std, n − 1). Several suffixes are tried in order (``--suffix m60 m59``: a run's last
checkpoint when it stopped one short).

``--plain-suffix``: the plain PPO runs' stage suffixes for the Table 1 layout (e.g. ``m60 m59``
for ``experiments/insertion_plain.sh``'s ``<obs>-gru-s<seed>-m60``), tried in order; the
representations are then read from the first ``OUT`` that holds them.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

REPS = ("cop", "vec", "pos", "mag", "taxel", "bin", "base")
SHAPES = ("circle", "diamond", "ellipse", "hexagon", "square", "triangle")
GROUPS = ("overall", "ood overall", "masked overall", "roundtrip overall")


def _rows(rows: list[dict], checkpoint: str = "-") -> dict:
    out = {r["condition"]: r for r in rows}
    out["checkpoint"] = checkpoint
    return out


def _load(path: Path) -> dict | None:
    f = path / "eval" / "results.json"
    if not f.exists():
        return None
    r = json.loads(f.read_text())
    return _rows(r["rows"], r["checkpoint"])


def zero_rows(trials: int = 10) -> dict:
    """Zero action on the insertion protocol (seeds as ``copskin eval`` of a seed-0 run)."""
    import torch

    from copskin import tasks
    from copskin.rl.checks import ZeroPolicy
    from copskin.rl.protocol import EVAL_SEED_OFFSET, protocol_for, rollout, summarize

    torch.set_num_threads(1)
    proto = protocol_for("insertion", trials=trials)
    per, groups = {}, {}
    for i, c in enumerate(proto.conditions):
        env = tasks.make("insertion", num_envs=trials, obs="cop", seed=EVAL_SEED_OFFSET + i, **c.overrides)
        r = rollout(ZeroPolicy(16), env)
        per[c.name] = {k: v.tolist() for k, v in r.items()}
        groups[c.name] = c.group
    return _rows(summarize("success", per, groups))


def _first(outs: list[str], name: str, suffixes) -> dict | None:
    """The results of run ``name`` + the first of ``suffixes`` found in the first ``OUT`` holding it."""
    for sfx in suffixes:
        tail = f"-{sfx}" if sfx else ""
        for out in outs:
            r = _load(Path(out) / "insertion" / f"{name}{tail}")
            if r:
                return r
    return None


def seeds_table(outs: list[str], seeds: list[int], suffix) -> list[str]:
    """Markdown lines: per representation, ``overall / ood / masked / roundtrip`` per seed and
    the mean ± std of each over the seeds found; ``suffix``: one stage suffix or several,
    tried in order."""
    import statistics

    suffixes = [suffix] if isinstance(suffix, str) else list(suffix)
    lines = ["| Representation | " + " | ".join(f"seed {s}" for s in seeds) + " | mean ± std over seeds |",
             "|---|" + "---|" * (len(seeds) + 1)]
    for rep in REPS:
        per = {}
        for s in seeds:
            r = _first(outs, f"{rep}-gru-s{s}", suffixes)
            if r:
                per[s] = [r[g]["success_rate"] for g in GROUPS]
        if not per:
            continue
        cells = [" / ".join(f"{v:.2f}" for v in per[s]) if s in per else "-" for s in seeds]
        cols = list(zip(*per.values()))
        stats = [f"{statistics.mean(c):.2f} ± {statistics.stdev(c):.2f}" if len(c) > 1 else f"{c[0]:.2f}"
                 for c in cols]
        lines.append(f"| {rep} | " + " | ".join(cells) + f" | {' / '.join(stats)} (n={len(per)}) |")
    return lines


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("out", nargs="+")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--seeds", type=int, nargs="+", default=None)
    p.add_argument("--suffix", nargs="+", default=["distill"],
                   help="with --seeds: distill | ts | '' (plain PPO) | m60 ...; several: tried in order")
    p.add_argument("--plain-suffix", nargs="+", default=[""],
                   help="the plain PPO runs' suffixes for the Table 1 layout, tried in order (e.g. m60 m59)")
    p.add_argument("--zero", action="store_true")
    p.add_argument("--json", default=None)
    a = p.parse_args(argv)
    if a.seeds:
        print(f"**Success rate over seeds** (stage '{' / '.join(x for x in a.suffix if x) or 'paper PPO'}'; per seed: "
              "nominal / OOD init / 40 % masked / round trip, 10 trials per shape and condition)\n")
        print("\n".join(seeds_table(a.out, a.seeds, a.suffix)))
        return 0
    root = Path(a.out[0]) / "insertion"
    table = []
    t = _load(root / f"teacher-mlp1-s{a.seed}")
    if t:
        table.append(("teacher (privileged, delayed)", "PPO", t))
    for stage, suffixes in (("paper PPO", a.plain_suffix), ("distilled", ["distill"]), ("fine-tuned", ["ts"])):
        for rep in REPS:
            r = _first(a.out, f"{rep}-gru-s{a.seed}", suffixes)
            if r:
                table.append((rep, stage, r))
    if a.zero:
        table.append(("zero action", "-", zero_rows()))
    cols = SHAPES + GROUPS
    print("**Success rate** (10 trials per shape and condition)\n")
    print("| Representation | stage | " + " | ".join(cols) + " |")
    print("|---|---|" + "---|" * len(cols))
    for name, stage, r in table:
        cells = [f"{r[c]['success_rate']:.2f}" if c in r else "-" for c in cols]
        print(f"| {name} | {stage} | " + " | ".join(cells) + " |")
    print("\n**Completion time (s)** of successful nominal trials, mean ± std\n")
    print("| Representation | stage | " + " | ".join(SHAPES + ("overall",)) + " |")
    print("|---|---|" + "---|" * (len(SHAPES) + 1))
    for name, stage, r in table:
        cells = []
        for c in SHAPES + ("overall",):
            x = r.get(c)
            ok = x is not None and x.get("completion_mean") == x.get("completion_mean")  # not NaN
            cells.append(f"{x['completion_mean']:.2f} ± {x['completion_std']:.2f}" if ok else "–")
        print(f"| {name} | {stage} | " + " | ".join(cells) + " |")
    if a.json:
        Path(a.json).write_text(json.dumps([{"name": n, "stage": s, **r} for n, s, r in table], indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
