"""The paper's evaluation protocol on trained runs (``copskin eval``, :mod:`copskin.cli.eval`).

For each run (its newest checkpoint unless ``checkpoint``), every condition of the task's
protocol (:mod:`.protocol`) runs ``trials`` trials. Written atomically into
``<run>/eval/``: ``results.json`` (config, per-trial outcomes, summary rows), ``results.csv``
(summary rows) and ``tables.md``; with several runs, the combined tables (runs of the same
representation and architecture pooled over seeds, one row each, as the paper's tables)
go to ``out`` (default: the first run's parent directory, ``eval.{md,csv,json}``). With
``out`` each run's files go to ``<out>/<task>/<run>/`` instead of ``<run>/eval/`` (an
evaluation under task overrides then leaves the run's own one as it is). A shipped policy
(``policies/<task>/<obs>/``, :func:`is_shipped`) keeps its committed ``eval/``: its results go
to ``<out or eval_out>/<task>/<obs>/``.

Tables (markdown): balancing — time-to-fall (s, mean ± std) per evaluation ball and overall;
insertion — success rate and completion time (s, mean ± std of successful trials) per shape
and overall, and the overall success under OOD initialisation, 40 % masked taxels and the
unmasked taxel round trip (``roundtrip``, the masked condition's reference). The episode cap
of the evaluation (the task config's ``eval_cap_s``: balancing 20 s, insertion 30 s) is
recorded as ``eval_cap_s`` in the JSON and under the tables. ``overrides`` set fields of the
task config of every condition (on top of the run's ``task_overrides``), e.g.
``{"eval_cap_s": 40}``.

The same protocol through the deployment stack in the emulated real world is
:mod:`copskin.hardware.world_eval` (``copskin eval --world emulator``).
"""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path

import torch

from copskin.io.files import atomic_write_text

from .config import RunConfig
from .protocol import EVAL_SEED_OFFSET, Protocol, protocol_for, rollout, summarize
from .runner import latest_checkpoint, load_policy, make_env

__all__ = ["evaluate_run", "evaluate_runs", "markdown_tables", "results_dir", "is_shipped"]

#: where evaluations of shipped policies go by default (their own ``eval/`` is the committed record)
SHIPPED_EVAL_ROOT = Path("eval_out")


def is_shipped(run_dir) -> bool:
    """A shipped policy directory (:mod:`.ship`): the export's ``policy.onnx`` at its top level
    (a training run keeps its export under ``export/``)."""
    return (Path(run_dir) / "policy.onnx").is_file()


def results_dir(run_dir, out=None) -> Path:
    """Where the evaluation of one run is written: with ``out``, ``<out>/<task dir>/<run dir>/``;
    else ``<run>/eval/`` of a training run, and for a shipped policy (whose ``eval/`` is the
    committed evaluation that docs and tests cite, never overwritten)
    ``eval_out/<task dir>/<obs dir>/`` under the working directory."""
    run_dir = Path(run_dir)
    if out is None and not is_shipped(run_dir):
        return run_dir / "eval"
    return Path(out if out is not None else SHIPPED_EVAL_ROOT) / run_dir.resolve().parent.name / run_dir.name


def _label(cfg) -> str:
    if getattr(cfg, "actor_obs", "actor") == "teacher":  # true state delayed like the touch: not a representation
        return "teacher (privileged)" if cfg.arch == "mlp" and cfg.history == 1 else f"teacher ({cfg.arch})"
    return cfg.obs if cfg.arch == "gru" else f"{cfg.obs} (mlp{cfg.history})"


def evaluate_run(run_dir, trials: int = 10, checkpoint=None, protocol: Protocol | None = None,
                 console=None, write: bool = True, overrides: dict | None = None, out=None) -> dict:
    """Evaluate one run; returns ``{"run", "label", "kind", "checkpoint", "eval_cap_s",
    "task_overrides", "conditions": {cond: its overrides}, "trials": {cond: per-trial lists},
    "groups", "rows", "written"}`` and (``write``) writes ``results.{json,csv}``, ``tables.md``
    into :func:`results_dir` (``<run>/eval/``; a shipped policy's under ``out`` or ``eval_out/``).
    ``overrides``: task config overrides for every condition (a condition's own win), also
    where the protocol reads ``eval_cap_s``."""
    run_dir, out_dir = Path(run_dir), out
    cfg = RunConfig.load(run_dir / "run.yaml")
    overrides = dict(overrides or {})
    proto = protocol or protocol_for(cfg.task, trials=trials, task_overrides={**cfg.task_overrides, **overrides})
    proto.validate()
    ckpt = Path(checkpoint) if checkpoint is not None else latest_checkpoint(run_dir)
    torch.set_num_threads(int(cfg.torch_threads))
    per, groups = {}, {}
    for i, cond in enumerate(proto.conditions):
        # one batch of `trials` environments; evaluation seeds are distinct from the training seeds
        env = make_env(cfg, seed_offset=EVAL_SEED_OFFSET + i, num_envs=proto.trials, **{**overrides, **cond.overrides})
        _, _, _, policy = load_policy(run_dir, ckpt, env=env)
        res = rollout(policy, env)
        per[cond.name] = {k: v.tolist() for k, v in res.items()}
        groups[cond.name] = cond.group
        if console is not None:
            console.print(f"  eval {run_dir.name} {cond.name}: " + _brief(proto.kind, per[cond.name]))
    rows = summarize(proto.kind, per, groups)
    out = {"run": str(run_dir), "label": _label(cfg), "kind": proto.kind, "checkpoint": ckpt.name,
           "trials_per_condition": proto.trials, "eval_cap_s": proto.eval_cap_s, "task_overrides": overrides,
           "conditions": {c.name: c.overrides for c in proto.conditions}, "trials": per, "groups": groups,
           "rows": rows}
    if write:
        dest = results_dir(run_dir, out_dir)
        _write(dest, [out])
        out["written"] = str(dest)
        if console is not None:
            console.print(f"  wrote {dest}/results.json" + (" (a shipped policy: its committed eval/ is left as it is)"
                                                           if is_shipped(run_dir) else ""))
    return out


def _brief(kind, rec) -> str:
    t = torch.tensor(rec["time_s"], dtype=torch.float64)
    if kind == "time_to_fall":
        return f"time-to-fall {t.mean():.2f} ± {t.std(unbiased=False):.2f} s, fell {sum(rec['terminated'])}/{len(t)}"
    return f"success {sum(rec['success'])}/{len(t)}"


def _pool(results: list[dict]) -> list[dict]:
    """Pool runs with the same label (representation + architecture) over seeds."""
    pooled: dict[str, dict] = {}
    for r in results:
        p = pooled.setdefault(r["label"], {"label": r["label"], "kind": r["kind"], "runs": [], "trials": {},
                                           "groups": r["groups"], "eval_cap_s": r.get("eval_cap_s")})
        if p["kind"] != r["kind"]:
            raise ValueError(f"eval runs: cannot pool {r['kind']} and {p['kind']} results for {r['label']!r}")
        if p["eval_cap_s"] != r.get("eval_cap_s"):
            raise ValueError(f"eval runs: cannot pool results with eval_cap_s {p['eval_cap_s']} and "
                             f"{r.get('eval_cap_s')} s for {r['label']!r}")
        p["runs"].append(r["run"])
        for c, rec in r["trials"].items():
            dst = p["trials"].setdefault(c, {k: [] for k in rec})
            for k, v in rec.items():
                dst[k].extend(v)
    for p in pooled.values():
        p["rows"] = summarize(p["kind"], p["trials"], p["groups"])
    return list(pooled.values())


def _fmt(m, s, digits=2) -> str:
    return "–" if m is None or (isinstance(m, float) and math.isnan(m)) else f"{m:.{digits}f} ± {s:.{digits}f}"


def markdown_tables(results: list[dict]) -> str:
    """The paper-style tables (one row per label) for results of one kind."""
    kinds = {r["kind"] for r in results}
    if len(kinds) != 1:
        raise ValueError(f"markdown_tables results: expected one protocol kind, got {sorted(kinds)}")
    kind = kinds.pop()
    rows0 = results[0]["rows"]
    lines = []
    if kind == "time_to_fall":
        cols = [r["condition"] for r in rows0]
        lines += ["**Ball balancing: time-to-fall (s), mean ± std over trials**", "",
                  "| Representation | " + " | ".join(cols) + " |", "|---" * (len(cols) + 1) + "|"]
        for res in results:
            by = {r["condition"]: r for r in res["rows"]}
            lines.append(f"| {res['label']} | " + " | ".join(
                _fmt(by[c]["time_to_fall_mean"], by[c]["time_to_fall_std"]) if c in by else "–" for c in cols) + " |")
    else:
        shapes = [r["condition"] for r in rows0 if r["group"] == "nominal" and r["condition"] != "overall"]
        cols = shapes + ["overall"]
        extra = [r["condition"] for r in rows0 if r["condition"].endswith(" overall")]
        lines += ["**Insertion: success rate per shape**", "",
                  "| Representation | " + " | ".join(cols + extra) + " |", "|---" * (len(cols) + len(extra) + 1) + "|"]
        for res in results:
            by = {r["condition"]: r for r in res["rows"]}
            lines.append(f"| {res['label']} | " + " | ".join(
                f"{by[c]['success_rate']:.2f}" if c in by else "–" for c in cols + extra) + " |")
        lines += ["", "**Insertion: completion time (s) of successful trials, mean ± std**", "",
                  "| Representation | " + " | ".join(cols) + " |", "|---" * (len(cols) + 1) + "|"]
        for res in results:
            by = {r["condition"]: r for r in res["rows"]}
            lines.append(f"| {res['label']} | " + " | ".join(
                _fmt(by[c]["completion_mean"], by[c]["completion_std"]) if c in by else "–" for c in cols) + " |")
    n = results[0].get("trials_per_condition") or rows0[0]["trials"]
    cap = results[0].get("eval_cap_s")
    lines += ["", f"{n} trials per condition per run; deterministic policy; evaluation seeds "
                  f"seed + {EVAL_SEED_OFFSET} + condition index"
                  + (f"; episode cap {cap:g} s (eval_cap_s)." if cap is not None else ".")]
    return "\n".join(lines) + "\n"


def _csv(results: list[dict]) -> str:
    keys = ["label", "condition", "group", "trials", "diverged"]
    extra = sorted({k for r in results for row in r["rows"] for k in row} - set(keys))
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=keys + extra)
    w.writeheader()
    for r in results:
        for row in r["rows"]:
            w.writerow({"label": r["label"], **row})
    return buf.getvalue()


def _write(out_dir: Path, results: list[dict], stem: str = "results") -> dict[str, Path]:
    out_dir = Path(out_dir)
    paths = {"json": out_dir / f"{stem}.json", "csv": out_dir / f"{stem}.csv", "md": out_dir / "tables.md"
             if stem == "results" else out_dir / f"{stem}.md"}
    atomic_write_text(paths["json"], json.dumps(results if len(results) > 1 else results[0], indent=1))
    atomic_write_text(paths["csv"], _csv(results))
    atomic_write_text(paths["md"], markdown_tables(results))
    return paths


def evaluate_runs(runs, trials: int = 10, out=None, console=None,
                  overrides: dict | None = None) -> tuple[list[dict], str]:
    """Evaluate several runs; write each run's files and (more than one run) the pooled tables
    to ``out``; returns ``(pooled results, markdown)``. ``overrides``: as :func:`evaluate_run`."""
    results = [evaluate_run(r, trials=trials, console=console, overrides=overrides, out=out) for r in runs]
    pooled = _pool(results)
    md = markdown_tables(pooled)
    if len(results) > 1:
        default = SHIPPED_EVAL_ROOT if any(is_shipped(r) for r in runs) else Path(runs[0]).parent
        _write(Path(out) if out else default, pooled, stem="eval")
    return pooled, md
