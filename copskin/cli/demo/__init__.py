"""``copskin demo``: the project's tour, one stage per capability.

1. Sensors — build the right-hand XELA layout (18 modules, 368 taxels) and the stream map.
2. CoP round trips — random presses (0.2–2 N, shear up to half the load) on every module type
   through ``cop_to_taxels``, 5 mN taxel noise, recovered with ``taxels_to_cop`` by the paper's
   estimator and by the refined one; a table of errors.
3. Whole hand — one frame of the 368-taxel stream reordered into modules and turned into 18
   CoPs in one batched call, with its latency.
4. Figures — module geometry with normals and a fingertip press (taxel arrows, both CoPs).
5. Later capabilities (``STAGES``, one module of this package each, named after what it shows):
   the hand in MuJoCo (``hand_presses``: one press per module, simulated CoP against the
   applied force), the tasks (``balance``, ``insertion``), calibration
   (``taxel_orientations``), actuator identification (``actuator_fit``), a short training run
   (``short_training``) and the shipped policy (``shipped_policy``) — each shown when its
   dependencies are installed.

The stages live here, in the command layer, so that the library packages they show import
neither argparse nor rich.

Every number printed is computed here, now; the JSON summary is written next to the figures.
"""

from __future__ import annotations

import argparse
import importlib
import json
import time
from pathlib import Path

from copskin.errors import nonnegative_float, output_dir, positive_int

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="demo_out", help="folder for figures and summary.json")
    parser.add_argument("--contacts", type=positive_int, default=1000,
                        help="random presses per module type and method (default 1000)")
    parser.add_argument("--noise", type=nonnegative_float, default=0.005,
                        help="taxel noise, standard deviation per axis in N (default 0.005)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-sim", action="store_true",
                        help="only the tactile stages (no MuJoCo, tasks, calibration, sysid, training)")


def _stage(console, title: str) -> None:
    console.rule(f"[bold]{title}")


def _sensors(console) -> dict:
    from rich.table import Table

    from copskin.tactile import xela

    hand = xela.allegro_right()
    table = Table(title="right Allegro hand, XELA uSkin")
    for col in ("module type", "count", "taxels each", "pitch (mm)"):
        table.add_column(col, justify="right" if col != "module type" else "left")
    kinds: dict[str, list] = {}
    for a in hand.values():
        kinds.setdefault(a.model, []).append(a)
    for model, arrays in kinds.items():
        table.add_row(model, str(len(arrays)), str(arrays[0].num_taxels), f"{arrays[0].pitch * 1e3:.3f}")
    total = sum(a.num_taxels for a in hand.values())
    table.add_row("total", str(len(hand)), str(total), "", style="bold")
    console.print(table)
    return {"modules": len(hand), "taxels": total}


def _round_trips(console, contacts: int, noise: float, seed: int) -> list[dict]:
    from rich.progress import track
    from rich.table import Table

    from copskin.tactile import xela
    from copskin.tactile.roundtrip import round_trip

    arrays = {"4x4 patch": xela.patch4x4(), "4x6 palm": xela.palm4x6(), "curved tip": xela.fingertip()}
    rows = []
    jobs = [(k, a, m) for k, a in arrays.items() for m in ("paper", "refined")]
    for kind, array, method in track(jobs, description="round trips", transient=True):
        t0 = time.perf_counter()
        s = round_trip(array, method, num=contacts, noise=noise, seed=seed).summary()
        rows.append({"module": kind, "method": method, **s, "seconds": time.perf_counter() - t0})
    table = Table(title=f"cop_to_taxels → {noise * 1e3:g} mN noise → taxels_to_cop, {contacts} presses each")
    for col in ("module", "method", "point mean (mm)", "point p95 (mm)", "force mean (%)", "force p95 (%)"):
        table.add_column(col, justify="left" if col in ("module", "method") else "right")
    for r in rows:
        table.add_row(r["module"], r["method"], f"{r['point_mean_mm']:.3f}", f"{r['point_p95_mm']:.3f}",
                      f"{r['force_mean_pct']:.2f}", f"{r['force_p95_pct']:.2f}",
                      style="green" if r["method"] == "refined" else None)
    console.print(table)
    console.print("The paper's force-weighted mean pulls the point toward the middle of the "
                  "pressed taxels; the refined fit removes that bias (its error is the noise floor).")
    return rows


def _whole_hand(console, seed: int) -> dict:
    import torch

    from copskin.tactile import xela
    from copskin.tactile.multi import MultiCoPModel

    hand = xela.allegro_right()
    model = MultiCoPModel(hand, normal_only=True)
    g = torch.Generator().manual_seed(seed)
    stream = 0.005 * torch.randn(xela.NUM_TAXELS, 3, generator=g)
    press = {"index_tip": 10, "thumb_tip": 14, "palm_2": 7}
    modules = xela.stream_to_modules(stream)
    for name, k in press.items():
        modules[name] = modules[name].clone()
        modules[name][k] += 1.0 * hand[name].normals[k].float()
    with torch.no_grad():
        for _ in range(3):
            res = model.taxels_to_cop([modules[n] for n in model.names])
        times = []
        for _ in range(50):
            t0 = time.perf_counter()
            res = model.taxels_to_cop([modules[n] for n in model.names])
            times.append(time.perf_counter() - t0)
    active = [n for n, a in zip(model.names, res.active.tolist()) if a]
    ms = sorted(times)[len(times) // 2] * 1e3
    console.print(f"one whole-hand frame (368 taxels, 5 mN noise, three 1 N presses): active modules "
                  f"{active}; CoP of all 18 modules in {ms:.2f} ms (median of 50, float32, paper method)")
    return {"active": active, "latency_ms": ms}


def _figures(console, out: Path) -> list[str]:
    from copskin.analysis.sensor_plots import plot_cop_demo, plot_modules

    written = [str(plot_modules(out / "modules.png")), str(plot_cop_demo(out / "cop.png"))]
    for p in written:
        console.print(f"wrote {p}")
    return written


# Later capabilities: ``(title, module of this package)``, each module exposing
# ``demo_stage(out_dir, console)`` and named after what it shows; its result goes into the
# summary under that name. A stage whose dependencies (MuJoCo, rsl-rl, ...) are not installed
# is skipped with a note.
STAGES = (
    ("the hand in MuJoCo", "hand_presses"),
    ("a balancing task", "balance"),
    ("peg-in-hole insertion", "insertion"),
    ("calibration of taxel orientations", "taxel_orientations"),
    ("actuator identification", "actuator_fit"),
    ("a short training run", "short_training"),
    ("the shipped cop policy balancing", "shipped_policy"),
)


def _optional_stage(console, out: Path, name: str):
    try:
        stage = importlib.import_module(f"{__name__}.{name}").demo_stage
    except ModuleNotFoundError as e:
        console.print(f"skipped: {e.name} is not installed (`pip install 'copskin[all]'`)", markup=False)
        return None
    return stage(out, console)


def run(args: argparse.Namespace) -> int:
    from rich.console import Console

    from copskin.tactile.geometry import atomic_write_text

    out = output_dir(args.out, "--out")
    console = Console()
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    summary: dict = {}
    _stage(console, "1 · XELA sensors")
    summary["sensors"] = _sensors(console)
    _stage(console, "2 · CoP round trips, paper vs refined")
    summary["round_trips"] = _round_trips(console, args.contacts, args.noise, args.seed)
    _stage(console, "3 · a whole-hand frame")
    summary["whole_hand"] = _whole_hand(console, args.seed)
    _stage(console, "4 · figures")
    summary["figures"] = _figures(console, out)
    if not args.no_sim:
        for k, (title, name) in enumerate(STAGES):
            _stage(console, f"{5 + k} · {title}")
            summary[name] = _optional_stage(console, out, name)
    summary["seconds"] = time.perf_counter() - t0
    atomic_write_text(out / "summary.json", json.dumps(summary, indent=2, default=str))
    console.print(f"[bold]demo finished in {summary['seconds']:.1f} s; summary in {out / 'summary.json'}")
    return 0
