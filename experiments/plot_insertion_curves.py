"""Training curves of the insertion experiment (issue 15): docs/img/insertion_curves.png.

    python experiments/plot_insertion_curves.py OUT0 [--students OUT] [--out docs/img/insertion_curves.png]

``OUT0`` is the directory of ``experiments/insertion_teacher.sh OUT0`` (stages ``OUT0/1`` …
``OUT0/4``); ``--students`` the directory of ``experiments/insertion_teacher_student.sh``
(default ``OUT0/4``; several may be given, e.g. a round-trip variant). Left: the teacher's
training-episode success rate and its curriculum difficulty over the four stages, against
cumulative env steps (stage boundaries dashed). Right: each student's success rate through
the distillation and the PPO fine-tuning, against cumulative env steps (the fine-tuning starts
where its distillation ended). Training episodes: stochastic actions, the curriculum's
randomization, 10 s cap — not the evaluation protocol's numbers (docs/results.md).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

REPS = ("cop", "vec", "pos", "mag", "taxel", "bin", "base")


def _metrics(run: Path) -> list[dict]:
    f = run / "metrics.jsonl"
    return [json.loads(line) for line in f.read_text().splitlines() if line.strip()] if f.exists() else []


def _series(rows: list[dict], key: str, offset: float = 0.0):
    xs, ys = [], []
    for r in rows:
        v = r.get("episode", {}).get(key, r.get(key))
        if v is None:
            continue
        xs.append(offset + r["env_steps"])
        ys.append(v)
    return xs, ys


def _smooth(ys, k: int = 5):
    out = []
    for i in range(len(ys)):
        w = ys[max(0, i - k + 1):i + 1]
        out.append(sum(w) / len(w))
    return out


def main(argv=None) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("out0")
    p.add_argument("--students", nargs="+", default=None)
    p.add_argument("--labels", nargs="+", default=None, help="a label per --students directory")
    p.add_argument("--stage-dirs", nargs=4, default=None, metavar="DIR",
                   help="the four teacher stages' directories, where they are not OUT0/1 ... OUT0/4")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default="docs/img/insertion_curves.png")
    a = p.parse_args(argv)
    out0 = Path(a.out0)
    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(12, 4.2))
    offset, bounds = 0.0, []
    names = {1: "1 straight heads", 2: "2 + yaw shaping", 3: "3 stronger shaping", 4: "4 chamfered heads"}
    xs_all, ys_all, cx, cy = [], [], [], []
    stage_dirs = [Path(d) for d in a.stage_dirs] if a.stage_dirs else [out0 / str(s) for s in (1, 2, 3, 4)]
    for s, sd in zip((1, 2, 3, 4), stage_dirs):
        rows = _metrics(sd / "insertion" / f"teacher-mlp1-s{a.seed}")
        if not rows:
            continue
        x, y = _series(rows, "episode/success", offset)
        xs_all += x
        ys_all += y
        dx, dy = _series(rows, "difficulty", offset)
        cx += dx
        cy += dy
        start, offset = offset, (x[-1] if x else offset)
        bounds.append((start, offset, names[s]))
    ax0.plot(xs_all, ys_all, color="0.75", lw=0.8)
    ax0.plot(xs_all, _smooth(ys_all), color="C0", lw=1.8, label="success (training episodes)")
    if cx:
        ax0.plot(cx, cy, color="C3", lw=1.2, ls=":", label="curriculum difficulty")
    for b0, b1, name in bounds:
        ax0.axvline(b1, color="0.5", ls="--", lw=0.8)
        ax0.text((b0 + b1) / 2, 0.02, name, ha="center", va="bottom", fontsize=7, color="0.3", rotation=90)
    ax0.set_title("privileged teacher (4 stages, experiments/insertion_teacher.sh)", fontsize=10)
    ax0.set_xlabel("env steps")
    ax0.set_ylim(0, 1.08)
    ax0.legend(loc="upper left", fontsize=8)
    dirs = [Path(d) for d in (a.students or [stage_dirs[3]])]
    labels = a.labels or [""] * len(dirs)
    styles = ["-", "--", ":"]
    for di, (d, lab) in enumerate(zip(dirs, labels)):
        for ri, rep in enumerate(REPS):
            dist = _metrics(d / "insertion" / f"{rep}-gru-s{a.seed}-distill")
            if not dist:
                continue
            x, y = _series(dist, "episode/success")
            ft = _metrics(d / "insertion" / f"{rep}-gru-s{a.seed}-ts")
            x2, y2 = _series(ft, "episode/success", x[-1] if x else 0.0)
            name = rep + (f" ({lab})" if lab else "")
            ax1.plot(x + x2, _smooth(y + y2), color=f"C{ri}", ls=styles[di % 3], lw=1.6, label=name)
            if x2:
                ax1.axvline(x2[0], color=f"C{ri}", ls=":", lw=0.6)
    ax1.set_title("students: distillation (teacher's actions mixed in, β 1 → 0), then PPO fine-tuning "
                  "(dotted)", fontsize=9)
    ax1.set_xlabel("env steps (per student)")
    ax1.set_ylim(0, 1.0)
    ax1.legend(fontsize=8)
    for ax in (ax0, ax1):
        ax.set_ylabel("success rate")
        ax.grid(alpha=0.3)
    fig.tight_layout()
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(a.out, dpi=110)
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
