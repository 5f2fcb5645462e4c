"""The tables of docs/results.md (issue 14) from the evaluation JSONs of the balance experiment.

    python experiments/summarize_balance.py OUT [--seed 0] [--zero] [--json FILE]
    python experiments/summarize_balance.py OUT [OUT ...] --seeds 0 1 2 [--suffix ts]

Reads ``OUT/balance/<run>/eval/results.json`` (``copskin eval``) and ``eval/train_check.json``
(the training-ball check of ``experiments/balance_teacher_student.sh``) of the teacher, every
distilled student (``<obs>-gru-s<seed>-distill``), every fine-tuned one (``-ts``) and the
fine-tuning continued to twice its budget (``-ts-long``, a copy resumed), and prints
the paper's Table 2 layout (time-to-fall per evaluation ball and overall, mean ± std over the
trials) with the training-ball check beside it. ``--zero`` adds zero action on the same
protocol (the evaluation's seeds, deterministic), computed here.

``--suffix`` other than the recipe's stages (e.g. ``m1000``, a checkpoint of
``experiments/balance_plain.sh``) adds its rows to that table.

``--seeds``: the across-seed table instead — per representation and stage (``--suffix``, default
the fine-tuned ``ts``) the overall time-to-fall and the training-ball check of each seed found
in any ``OUT``, their mean and the standard deviation of the seed means (the spread a reader
should compare representations by).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

REPS = ("cop", "vec", "pos", "mag", "taxel", "bin", "base")
BALLS = ("tennis", "baseball", "moon", "field_hockey", "overall")


def _row(path: Path) -> dict | None:
    f = path / "eval" / "results.json"
    if not f.exists():
        return None
    r = json.loads(f.read_text())
    out = {row["condition"]: (row["time_to_fall_mean"], row["time_to_fall_std"]) for row in r["rows"]}
    out["checkpoint"] = r["checkpoint"]
    c = path / "eval" / "train_check.json"
    if c.exists():
        chk = json.loads(c.read_text())
        out["train"] = chk["trained"]["duration_s"]
        out["train_zero"] = chk["zero"]["duration_s"]
        out["train_untrained"] = chk["untrained"]["duration_s"]
    return out


def zero_rows(trials: int = 10) -> dict:
    """Zero action on the balance protocol (seeds as ``copskin eval`` of a seed-0 run)."""
    import torch

    from copskin import tasks
    from copskin.rl.checks import ZeroPolicy
    from copskin.rl.protocol import EVAL_SEED_OFFSET, protocol_for, rollout, summarize

    torch.set_num_threads(1)
    proto = protocol_for("balance", trials=trials)
    per, groups = {}, {}
    for i, c in enumerate(proto.conditions):
        env = tasks.make("balance", num_envs=trials, obs="cop", seed=EVAL_SEED_OFFSET + i, **c.overrides)
        r = rollout(ZeroPolicy(16), env)
        per[c.name] = {k: v.tolist() for k, v in r.items()}
        groups[c.name] = c.group
    rows = summarize("time_to_fall", per, groups)
    return {row["condition"]: (row["time_to_fall_mean"], row["time_to_fall_std"]) for row in rows}


def seeds_table(outs: list[str], seeds: list[int], suffix: str) -> list[str]:
    """Markdown lines of the across-seed table (module docstring)."""
    import statistics

    lines = ["| Representation | " + " | ".join(f"seed {s}" for s in seeds) + " | mean ± std over seeds | "
             "training ball, per seed (of 10 s) |", "|---|" + "---|" * (len(seeds) + 2)]
    names = [("teacher", "teacher-mlp1-s{s}")] + [(r, f"{r}-gru-s{{s}}-{suffix}") for r in REPS]
    for name, pattern in names:
        per = {}
        for s in seeds:
            for o in outs:
                r = _row(Path(o) / "balance" / pattern.format(s=s))
                if r:
                    per[s] = r
                    break
        if not per:
            continue
        means = [per[s]["overall"][0] for s in seeds if s in per]
        cells = [f"{per[s]['overall'][0]:.2f}" if s in per else "-" for s in seeds]
        agg = f"{statistics.mean(means):.2f} ± {statistics.stdev(means):.2f}" if len(means) > 1 else f"{means[0]:.2f}"
        tr = " / ".join(f"{per[s]['train']:.2f}" if s in per and "train" in per[s] else "-" for s in seeds)
        lines.append(f"| {name} | " + " | ".join(cells) + f" | {agg} (n={len(means)}) | {tr} |")
    return lines


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("out", nargs="+")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--seeds", type=int, nargs="+", default=None)
    p.add_argument("--suffix", default="ts")
    p.add_argument("--zero", action="store_true")
    p.add_argument("--json", default=None)
    a = p.parse_args(argv)
    if a.seeds:
        print("\n".join(seeds_table(a.out, a.seeds, a.suffix)))
        return 0
    root = Path(a.out[0]) / "balance"
    table = []
    t = _row(root / f"teacher-mlp1-s{a.seed}")
    if t:
        table.append(("teacher (privileged, delayed)", "PPO", t))
    stages = [("distilled", "distill"), ("fine-tuned", "ts"), ("fine-tuned, 2× (800 it.)", "ts-long")]
    if a.suffix not in [sfx for _, sfx in stages]:  # e.g. m1000: a checkpoint of the plain recipe
        stages.append((a.suffix, a.suffix))
    for stage, suffix in stages:
        for rep in REPS:
            r = _row(root / f"{rep}-gru-s{a.seed}-{suffix}")
            if r:
                table.append((rep, stage, r))
    if a.zero:
        table.append(("zero action", "-", zero_rows()))
    print("| Representation | stage | " + " | ".join(BALLS) + " | training ball (of 10 s) |")
    print("|---|---|" + "---|" * (len(BALLS) + 1))
    for name, stage, r in table:
        cells = [f"{r[b][0]:.2f} ± {r[b][1]:.2f}" if b in r else "-" for b in BALLS]
        tr = f"{r['train']:.2f}" if "train" in r else "-"
        print(f"| {name} | {stage} | " + " | ".join(cells) + f" | {tr} |")
    if a.json:
        Path(a.json).write_text(json.dumps([{"name": n, "stage": s, **r} for n, s, r in table], indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
