"""Wall and CPU time of ``copskin calibrate fit``'s default held-out selection (``--mapping auto``:
:func:`copskin.calibration.validation.select_and_fit` over every candidate), per candidate, and
a check that another revision of the code selects the same thing (issue 16, "the selection's
cost"; docs/benchmarks.md).

Datasets (the project's own generators, as tests/calibration and
``benchmarks/calibration_independent.py`` build them; 2 mN·m torque and 5 mN reading noise,
hidden rotations ≤ 30°, 10 % idle frames):

* ``halfspace-tip``, ``halfspace-middle``: the clean independent half-space
  (``tests/calibration/halfspace.py``), 2400 frames, seed 0, one pose — every candidate is
  rejected there, so all seven are scored (the slow case of the issue);
* ``halfspace-middle-corrupted``: the same skin with shear, gain error, crosstalk and offsets,
  600 frames;
* ``boussinesq-middle``: the project's ``boussinesq`` layer (``synthetic_recording``), 400
  frames, seed 2 — ``symmetric`` is accepted there;
* ``boussinesq-tip``: the same on the tip, 600 frames, seed 1;
* ``kernel-tip``: the project's elastic layer, 600 frames, seed 0 — ``configured`` is accepted.

Modes:

    PYTHONPATH=. python benchmarks/calibration_selection.py [--datasets ...] [--save out.pkl]
        # run the selection, print per-candidate times, save every output
    PYTHONPATH=. python benchmarks/calibration_selection.py --compare old.pkl new.pkl
        # the largest differences between two saved runs (same datasets)
    PYTHONPATH=. python benchmarks/calibration_selection.py --baseline DIR [--repeats 3]
        # time the selection with the copskin package under DIR against this tree's, alternating
        # the two in fresh processes (same load for both), medians and the ratio baseline / this

(``DIR``: e.g. a ``git worktree add /tmp/base <rev>`` checkout.) Torch runs on one thread, as
in the other calibration benchmarks.
"""

from __future__ import annotations

import argparse
import os
import pickle
import statistics
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "calibration"))

DATASETS = ("halfspace-tip", "halfspace-middle", "halfspace-middle-corrupted", "boussinesq-middle",
            "boussinesq-tip", "kernel-tip")
CLEAN = dict(shear=0.0, gain_err=0.0, crosstalk=0.0, offset=0.0)


def build(name: str):
    """``(problem, true rotations)`` of dataset ``name`` (module docstring)."""
    from copskin.calibration.problem import prepare
    from copskin.calibration.synthetic import synthetic_recording

    if name.startswith("halfspace"):
        from halfspace import halfspace_recording

        module = "index_tip" if "-tip" in name else "index_middle"
        frames = 600 if name.endswith("corrupted") else 2400
        kw = {} if name.endswith("corrupted") else CLEAN
        rec, Rt, kin = halfspace_recording(module, T=frames - frames // 10, idle=frames // 10, seed=0,
                                           poses=((0.0, 0.3, 0.3, 0.3),), **kw)
    else:
        family, part = name.split("-")
        module = {"tip": "index_tip", "middle": "index_middle"}[part]
        frames, seed = {"boussinesq-middle": (400, 2), "boussinesq-tip": (600, 1), "kernel-tip": (600, 0)}[name]
        rec, Rt, kin = synthetic_recording(module, T=frames - frames // 10, idle=frames // 10, response=family,
                                           tau_noise=0.002, taxel_noise=0.005, seed=seed)
    return prepare(rec, kinematics=kin), Rt


def run(name: str) -> dict:
    """Select on dataset ``name`` with the default candidates and folds; every output and the
    wall / CPU seconds of the whole selection and of each candidate's cross-validation."""
    import torch

    from copskin.calibration import validation as V
    from copskin.calibration.orientation import FitConfig

    torch.set_num_threads(1)
    prob, Rt = build(name)
    times = {}
    inner = V.cross_validate

    def timed(problem, config, cand="configured", *a, **k):
        t0, c0 = time.perf_counter(), time.process_time()
        out = inner(problem, config, cand, *a, **k)
        times[cand] = (time.perf_counter() - t0, time.process_time() - c0)
        return out

    V.cross_validate = timed
    try:
        t0, c0 = time.perf_counter(), time.process_time()
        sel = V.select_and_fit(prob, FitConfig())
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    finally:
        V.cross_validate = inner
    scores = {n: dict(rms=s.rms, rms_nominal=s.rms_nominal, floor=s.floor, bound=s.bound, accepted=s.accepted,
                      skipped=s.skipped, kinds=s.kinds, folds=len(s.fold_rotations),
                      fold_rotations=np.asarray(s.fold_rotations)) for n, s in sel.scores.items()}
    return dict(name=name, frames=int(prob.num_samples), chosen=sel.chosen, scores=scores, wall=wall, cpu=cpu,
                times=times, truth=np.asarray(Rt),
                rotations=None if sel.result is None else np.asarray(sel.result.rotations),
                angle_std_deg=None if sel.angle_std_deg is None else np.asarray(sel.angle_std_deg))


def _angle_deg(a, b) -> float:
    """Largest geodesic angle (deg) between rotation stacks ``a``, ``b`` (..., 3, 3), as
    ``2 asin(‖a − b‖_F / (2√2))`` (exact for rotations; ``arccos`` of the trace loses digits
    below ≈ 1e-6 deg)."""
    fro = np.sqrt(((np.asarray(a) - np.asarray(b)) ** 2).sum((-1, -2)))
    return float(np.degrees(2.0 * np.arcsin(np.clip(fro / (2.0 * np.sqrt(2.0)), 0.0, 1.0))).max())


def compare(old: list, new: list) -> float:
    """Print, per dataset, whether the choice and every verdict agree and the largest relative
    difference of the held-out RMS values and the largest angle between fold / final rotations;
    returns the largest relative RMS difference over all."""
    worst = 0.0
    for o, n in zip(old, new):
        assert o["name"] == n["name"], (o["name"], n["name"])
        same = o["chosen"] == n["chosen"] and list(o["scores"]) == list(n["scores"])
        rel, ang = 0.0, 0.0
        for c, so in o["scores"].items():
            sn = n["scores"].get(c)
            if sn is None:
                same = False
                continue
            same &= so["accepted"] == sn["accepted"] and so["skipped"] == sn["skipped"] and so["folds"] == sn["folds"]
            for k in ("rms", "rms_nominal", "floor", "bound"):
                if so[k] is not None:
                    rel = max(rel, abs(so[k] - sn[k]) / abs(so[k]))
            if so["fold_rotations"].shape == sn["fold_rotations"].shape:
                ang = max(ang, _angle_deg(so["fold_rotations"], sn["fold_rotations"]))
        if o["rotations"] is not None and n["rotations"] is not None:
            ang = max(ang, _angle_deg(o["rotations"], n["rotations"]))
        std = 0.0 if o["angle_std_deg"] is None else float(np.abs(o["angle_std_deg"] - n["angle_std_deg"]).max())
        worst = max(worst, rel)
        verdict = ", ".join(f"{c} {s['rms'] / s['floor']:.4f}x{'*' if s['accepted'] else ''}"
                            for c, s in n["scores"].items() if s["floor"])
        print(f"{n['name']:28s} same choice and verdicts: {same}  chosen {n['chosen']}  max rel. RMS diff "
              f"{rel:.1e}  max rotation diff {ang:.1e} deg  max std diff {std:.1e} deg  ({verdict})")
    return worst


def _time_child(name: str, path: str) -> tuple[float, float]:
    env = dict(os.environ, PYTHONPATH=path)
    out = subprocess.run([sys.executable, __file__, "--datasets", name, "--quiet"], env=env, check=True,
                         capture_output=True, text=True).stdout
    wall, cpu = out.strip().splitlines()[-1].split()[-2:]
    return float(wall), float(cpu)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--datasets", nargs="*", default=list(DATASETS), choices=DATASETS)
    ap.add_argument("--save", type=Path)
    ap.add_argument("--compare", nargs=2, type=Path)
    ap.add_argument("--baseline", type=Path, help="a checkout whose copskin is the baseline")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--quiet", action="store_true", help="print only 'wall cpu' per dataset")
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    if args.compare:
        old, new = (pickle.loads(p.read_bytes()) for p in args.compare)
        compare(old, new)
        return
    if args.baseline:
        print(f"load average at start: {os.getloadavg()[0]:.1f}")
        print("| dataset | baseline wall / CPU (s) | this wall / CPU (s) | ratio wall / CPU |")
        print("|---|---|---|---|")
        for name in args.datasets:
            base, this = [], []
            for _ in range(args.repeats):
                base.append(_time_child(name, str(args.baseline.resolve())))
                this.append(_time_child(name, str(ROOT)))
            bw, bc = (statistics.median(x) for x in zip(*base))
            tw, tc = (statistics.median(x) for x in zip(*this))
            print(f"| {name} | {bw:.1f} / {bc:.1f} | {tw:.1f} / {tc:.1f} | {bw / tw:.1f} / {bc / tc:.1f} |", flush=True)
        print(f"load average at end: {os.getloadavg()[0]:.1f}")
        return
    out = []
    for name in args.datasets:
        r = run(name)
        out.append(r)
        if args.quiet:
            print(f"{name} {r['wall']:.2f} {r['cpu']:.2f}", flush=True)
            continue
        cand = ", ".join(f"{c} {w:.1f}/{cp:.1f}" for c, (w, cp) in r["times"].items())
        verdict = ", ".join(f"{c} –" if s["skipped"] else f"{c} {s['rms'] / s['floor']:.2f}x" for c, s in r["scores"].items())
        print(f"{name} ({r['frames']} contact frames): chosen {r['chosen']} ({verdict}); selection wall "
              f"{r['wall']:.1f} s, CPU {r['cpu']:.1f} s; per candidate wall/CPU s: {cand}; load "
              f"{os.getloadavg()[0]:.1f}", flush=True)
    if args.save:
        args.save.write_bytes(pickle.dumps(out))


if __name__ == "__main__":
    main()
