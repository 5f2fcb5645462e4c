"""The tables of docs/results.md (issue 15) from the evaluation JSONs of the insertion experiment.

    python experiments/summarize_insertion.py OUT [--seed 0] [--zero] [--json FILE]

Reads ``OUT/insertion/<run>/eval/results.json`` (``copskin eval``, made by
``experiments/insertion_teacher_student.sh``) of the teacher, every distilled student
(``<obs>-gru-s<seed>-distill``), every fine-tuned one (``-ts``) and plain PPO runs
(``<obs>-gru-s<seed>``, the paper's recipe), and prints the paper's Table 1 layout: success
rate per shape and overall for nominal, OOD init, 40 % masked and the unmasked round trip,
then the completion time (s, successful trials, mean ± std). ``--zero`` adds zero action on
the same protocol (the evaluation's seeds and cap), computed here.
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


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("out")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--zero", action="store_true")
    p.add_argument("--json", default=None)
    a = p.parse_args(argv)
    root = Path(a.out) / "insertion"
    table = []
    t = _load(root / f"teacher-mlp1-s{a.seed}")
    if t:
        table.append(("teacher (privileged, delayed)", "PPO", t))
    for stage, suffix in (("paper PPO", ""), ("distilled", "-distill"), ("fine-tuned", "-ts")):
        for rep in REPS:
            r = _load(root / f"{rep}-gru-s{a.seed}{suffix}")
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
