"""``copskin eval RUN [RUN ...]``: the paper's evaluation protocol on trained runs.

For each run (its newest checkpoint unless ``--checkpoint``), every condition of the task's
protocol (:mod:`.protocol`) runs ``--trials`` trials. Written atomically into
``<run>/eval/``: ``results.json`` (config, per-trial outcomes, summary rows), ``results.csv``
(summary rows) and ``tables.md``; with several runs, the combined tables (runs of the same
representation and architecture pooled over seeds, one row each, as the paper's tables)
go to ``--out`` (default: the first run's parent directory, ``eval.{md,csv,json}``). With
``--out`` each run's files go to ``<out>/<task>/<run>/`` instead of ``<run>/eval/`` (an
evaluation under ``--set`` then leaves the run's own one as it is). A shipped policy
(``policies/<task>/<obs>/``, :func:`is_shipped`) keeps its committed ``eval/``: its results go
to ``<--out or eval_out>/<task>/<obs>/``.

Tables (markdown): balancing — time-to-fall (s, mean ± std) per evaluation ball and overall;
insertion — success rate and completion time (s, mean ± std of successful trials) per shape
and overall, and the overall success under OOD initialisation, 40 % masked taxels and the
unmasked taxel round trip (``roundtrip``, the masked condition's reference). The episode cap
of the evaluation (the task config's ``eval_cap_s``: balancing 20 s, insertion 30 s) is
recorded as ``eval_cap_s`` in the JSON and under the tables. ``--set KEY=VALUE`` overrides
the task config of every condition (on top of the run's ``task_overrides``), e.g. ``--set
eval_cap_s=40``.

``--world emulator`` runs the same protocol (conditions, seeds, cap, metric) through the
deployment stack instead of the simulator (:mod:`copskin.hardware.world_eval`): an emulated
"real" world described by ``--world-config`` (default ``copskin/hardware/data/real.yaml``,
:mod:`copskin.hardware.world_config`), the emulator's XELA server, the client with
``--world-calibration``, CoP, the exported ONNX policy and the safety layer. Each policy
directory needs ``policy.onnx`` and ``policy.yaml``; results go to
``<dir>/eval/world_<name>.{json,md}`` (or ``--out``), next to — never over — the simulator's
``results.json``, and the table puts both side by side.
"""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path

import torch

from copskin import tasks
from copskin.errors import UsageError, input_file, output_dir, positive_int, user_input
from copskin.io.files import atomic_write_text

from .config import RunConfig, check_run_dirs
from .protocol import EVAL_SEED_OFFSET, Protocol, protocol_for, rollout, summarize
from .runner import latest_checkpoint, load_policy, make_env, task_name
from .train import _pairs

__all__ = ["evaluate_run", "evaluate_runs", "markdown_tables", "add_arguments", "run", "results_dir", "is_shipped"]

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


def add_arguments(p) -> None:
    p.add_argument("runs", nargs="+", metavar="RUN", help="run directories (with run.yaml and model_<k>.pt)")
    p.add_argument("--trials", type=positive_int, default=10, help="trials per condition (default 10, as the paper)")
    p.add_argument("--checkpoint", default=None, help="a checkpoint file (single run; default: the newest)")
    p.add_argument("--out", default=None,
                   help="where the results go: each run's under OUT/<task>/<run>/ (default: <run>/eval/; a "
                        "shipped policy's, whose committed eval/ is never overwritten, eval_out/<task>/<obs>/) "
                        "and the pooled tables of several runs (default: the first run's parent)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="task config override for every condition (YAML value), e.g. --set eval_cap_s=40")
    p.add_argument("--world", choices=("sim", "emulator"), default="sim",
                   help="'sim': the training simulator (default); 'emulator': through the deployment stack in the "
                        "emulated real world (docs/world.md)")
    p.add_argument("--world-config", default=None, metavar="YAML",
                   help="with --world emulator: the world's gap (default copskin/hardware/data/real.yaml)")
    p.add_argument("--world-calibration", default="truth", metavar="truth|nominal|YAML",
                   help="with --world emulator: the skin calibration the client uses: 'truth' (the emulated skin's "
                        "true file), 'nominal' (none), or a calibration YAML (hw check / calibrate fit)")
    p.add_argument("--cop-method", choices=("paper", "refined"), default=None,
                   help="with --world emulator: the deploy observation's taxels -> CoP estimator (refined, or paper: "
                        "the paper's weighted mean); default as copskin deploy: the policy's own when it trained "
                        "through the taxels, else refined")
    p.add_argument("--cop-normal", choices=("estimate", "surface"), default=None,
                   help="with --world emulator: the normal of the normal-only CoP force: the sensing surface's at "
                        "the estimated point, as the simulator projects, or the estimator's n_cop (the paper's); "
                        "default as --cop-method (else surface)")
    p.add_argument("--observation", choices=("deploy", "oracle"), default="deploy",
                   help="with --world emulator: 'deploy' (taxels -> CoP, the hardware path) or 'oracle' (the "
                        "simulator's contact observation of the world's true state: a diagnostic)")
    p.add_argument("--ball", action="append", default=None, metavar="NAME",
                   help="with --world emulator: only these conditions (repeatable; default all)")


def run(args) -> int:
    from rich.console import Console

    if getattr(args, "world", "sim") == "emulator":
        return _run_world(args)
    check_run_dirs(args.runs, checkpoint=args.checkpoint)
    if args.out is not None:
        output_dir(args.out, "--out")
    over = _pairs(getattr(args, "set", []), "--set")
    if over:
        for r in args.runs:  # the run's task config under --set: checked before any rollout
            cfg = RunConfig.load(Path(r) / "run.yaml")
            with user_input("--set"):
                tasks.make_config(task_name(cfg.task), num_envs=1, **{**cfg.task_overrides, **over})
    console = Console()
    if args.checkpoint is not None:
        res = evaluate_run(args.runs[0], trials=args.trials, checkpoint=args.checkpoint, console=console,
                           overrides=over, out=args.out)
        console.print(markdown_tables([res]))
        return 0
    _, md = evaluate_runs(args.runs, trials=args.trials, out=args.out, console=console, overrides=over)
    console.print(md)
    return 0


def _run_world(args) -> int:
    """``copskin eval ... --world emulator`` (module docstring); every argument checked first."""
    import yaml
    from rich.console import Console

    from copskin.hardware.world_config import WorldConfig, default_world_path
    from copskin.hardware.world_eval import CALIBRATIONS, evaluate_in_world, world_tables

    if args.checkpoint is not None:
        raise UsageError("--checkpoint: not with --world emulator (the world runs the exported policy.onnx)")
    dirs = check_run_dirs(args.runs, need_checkpoint=False, need=("policy.onnx", "policy.yaml"))
    torch.set_num_threads(1)  # the deploy loop's tensors are tiny: as copskin deploy
    for d, r in zip(dirs, args.runs):
        task = RunConfig.load(d / "run.yaml").task
        if task != "balance":
            raise UsageError(f"RUN {r}: task {task!r}; --world emulator runs the balance protocol only")
    path = default_world_path() if args.world_config is None else input_file(args.world_config, "--world-config")
    with user_input(f"--world-config {path}", (ValueError, TypeError, yaml.YAMLError)):
        world = WorldConfig.load(path)
    cal = args.world_calibration
    if cal not in CALIBRATIONS:  # a file: checked here, loaded (again) by the evaluation, named in its output
        from copskin.hardware.calibration import XelaCalibration

        input_file(cal, "--world-calibration")
        with user_input(f"--world-calibration {cal}", (ValueError, KeyError, TypeError, yaml.YAMLError)):
            XelaCalibration.load(cal)
    if args.out is not None:
        output_dir(args.out, "--out")
    over = _pairs(getattr(args, "set", []), "--set")

    for d in dirs:
        with user_input("--set"):
            proto = protocol_for("balance", task_overrides={**RunConfig.load(d / "run.yaml").task_overrides, **over})
    if args.ball:
        names = [c.name for c in proto.conditions]
        bad = [b for b in args.ball if b not in names]
        if bad:
            raise UsageError(f"--ball {bad[0]}: expected one of {names}")
    console = Console()
    results = []
    for d, r in zip(dirs, args.runs):
        with user_input(f"RUN {r}", (ValueError,)):
            sim_path = d / "eval" / "results.json"
            import json as _json

            sim_trials = _json.loads(sim_path.read_text())["trials_per_condition"] if sim_path.is_file() else 10
            if args.trials > sim_trials:
                raise ValueError(f"--trials {args.trials}: at most the simulator's {sim_trials} trials per condition "
                                 f"(eval/results.json), so every trial is paired")
        res = evaluate_in_world(d, world, trials=args.trials, calibration=cal, overrides=over, console=console,
                                out=args.out, conditions=args.ball, cop_method=args.cop_method,
                                observation=args.observation, cop_normal=args.cop_normal)
        results.append(res)
        console.print(f"wrote {res['written']['json']}")
    console.print(world_tables(results))
    return 0
