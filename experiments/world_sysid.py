"""Actuator identification on the emulated world's hand, against the world's true servos
(issue 18 bring-up, issue 16 item 4). Numbers in docs/world.md ("Bring-up on the world:
actuator identification") and docs/sysid.md come from this script.

Runs, through ``copskin.cli.main`` exactly as typed (each command is printed):

1. ``copskin sysid probe --out plan.h5 --joints JOINTS``
2. ``copskin sysid record plan.h5 --world emulator --out rec.h5`` (writes ``rec.truth.yaml``)
3. ``copskin sysid fit rec.h5 --out act_nodelay.yaml --truth rec.truth.yaml`` (no delay in the model)
4. ``copskin sysid fit rec.h5 --out act.yaml --fit-delay 0.03 --truth rec.truth.yaml``
5. a held-out check: another plan (``heldout.yaml``: larger step, smaller ramp, other chirp)
   recorded with another noise draw (``--trial`` + 1), replayed with the nominal and the
   identified parameters (each at 0 delay, as a task's simulator without a command delay, and
   at the identified delay); RMS against the recording and its noise floor;
6. what a task with the plan's gains loads from each file (``dynamics_for_gains``, the call in
   ``copskin/tasks/base.py``): the rejected file is skipped, the accepted one used.

Reports per joint and parameter the error against the world's truth (``rec.truth.yaml``:
real.yaml's factors on the nominal model) for the nominal model, the fit without the delay (its
values are in the rejected file's ``fit.fitted``) and the fit with it; ``kv`` is compared as
``kv + damping`` (the fit keeps the nominal damping 0.1; the world's is 0.15; only the sum is
identifiable, docs/sysid.md §4).

Usage: ``PYTHONPATH=. python experiments/world_sysid.py [--joints index] [--out DIR] [--threads 2]``
(writes ``DIR/world_sysid_<joints>[_trial<N>].json``; default ``DIR`` = ``experiments/results``; the
recordings and actuator files go to ``--work``, default ``/tmp/world_sysid_<joints>/``).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np
import yaml

HELDOUT = dict(step_amplitude=0.3, ramp_amplitude=0.2, chirp_amplitude=0.15, chirp_duration=2.0)


def _run(argv: list[str]) -> tuple[int, float]:
    from copskin.cli import main

    print("$ copskin " + " ".join(argv), flush=True)
    t0 = time.perf_counter()
    rc = main(argv)
    dt = time.perf_counter() - t0
    print(f"  -> exit {rc} ({dt:.1f} s)", flush=True)
    return rc, dt


def _errors(values: dict, truth: dict, joints, cols) -> dict:
    """Per joint: percent error of kp, kv + damping, friction loss against the truth."""
    out = {}
    for j, c in zip(joints, cols):
        out[j] = {"kp": 100 * (values["kp"][c] / truth["kp"][c] - 1),
                  "kv+damping": 100 * ((values["kv"][c] + values["damping"][c]) / (truth["kv"][c] + truth["damping"][c]) - 1),
                  "frictionloss": 100 * (values["frictionloss"][c] / truth["frictionloss"][c] - 1)}
    return out


def _replay_rms(rec, dyn, joints, delay: float) -> float:
    from copskin.sysid.identify import Objective
    from copskin.sysid.replay import Replay
    from copskin.sysid.space import ParameterSpace, default_bounds

    space = ParameterSpace(tuple(joints), ("kp",), default_bounds(rec.kp, rec.kv), dyn)
    with Replay(rec, mode="continuous", command_delay=delay) as rp:
        obj = Objective(rp, space, dyn)
        return 1e3 * math.sqrt(float(obj.cost(space.from_dynamics(dyn)[None])[0]))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--joints", default="index")
    ap.add_argument("--out", default="experiments/results")
    ap.add_argument("--threads", default="2")
    ap.add_argument("--fit-delay", default="0.03")
    ap.add_argument("--trial", default="0", help="the world's noise draw of the fitted recording (held-out: +1)")
    ap.add_argument("--work", default=None, help="working files (default /tmp/world_sysid_<joints>)")
    args = ap.parse_args()

    from copskin.robot.dynamics import HandDynamics
    from copskin.robot.hand_data import JOINT_NAMES
    from copskin.sysid.actuators import load_actuators
    from copskin.sysid.identify import noise_floor
    from copskin.sysid.recording import read_recording

    tag = args.joints.replace(",", "_") + (f"_trial{args.trial}" if args.trial != "0" else "")
    d = Path(args.work or f"/tmp/world_sysid_{tag}")
    d.mkdir(parents=True, exist_ok=True)
    f = {k: str(d / n) for k, n in dict(plan="plan.h5", rec="rec.h5", truth="rec.truth.yaml",
                                        nodelay="act_nodelay.yaml", act="act.yaml", hcfg="heldout.yaml",
                                        hplan="plan_heldout.h5", hrec="rec_heldout.h5").items()}
    runs = {}
    runs["probe"] = _run(["sysid", "probe", "--out", f["plan"], "--joints", args.joints])
    runs["record"] = _run(["sysid", "record", f["plan"], "--world", "emulator", "--out", f["rec"], "--trial", args.trial])
    runs["fit_nodelay"] = _run(["sysid", "fit", f["rec"], "--out", f["nodelay"], "--truth", f["truth"],
                                "--threads", args.threads])
    runs["fit_delay"] = _run(["sysid", "fit", f["rec"], "--out", f["act"], "--truth", f["truth"], "--threads",
                              args.threads, "--fit-delay", args.fit_delay])
    Path(f["hcfg"]).write_text(yaml.safe_dump(HELDOUT))
    runs["probe_heldout"] = _run(["sysid", "probe", "--out", f["hplan"], "--joints", args.joints,
                                  "--config", f["hcfg"]])
    runs["record_heldout"] = _run(["sysid", "record", f["hplan"], "--world", "emulator", "--out", f["hrec"],
                                   "--trial", str(int(args.trial) + 1)])

    rec = read_recording(f["rec"])
    joints = list(rec.probed_joints())
    cols = [JOINT_NAMES.index(j) for j in joints]
    truth = load_actuators(f["truth"]).dynamics.per_joint()
    nominal = HandDynamics(kp=rec.kp, kv=rec.kv).per_joint()
    nod, act = load_actuators(f["nodelay"]), load_actuators(f["act"])
    fitted_nod = dict(nominal)
    for p, v in (nod.fit.get("fitted") or {}).items():  # the rejected fit's own values
        fitted_nod[p] = nominal[p].copy()
        fitted_nod[p][cols] = v
    if not nod.fit.get("fitted"):
        fitted_nod = nod.dynamics.per_joint()
    ident = act.dynamics.per_joint()
    table = {"nominal": _errors(nominal, truth, joints, cols),
             "fit, no delay": _errors(fitted_nod, truth, joints, cols),
             "fit, --fit-delay": _errors(ident, truth, joints, cols)}
    hrec = read_recording(f["hrec"])
    delay = float(act.fit["command_delay_s"])
    hnoise = 1e3 * noise_floor(hrec.q[:, cols])
    held = {}
    for name, dyn in (("nominal", HandDynamics(kp=rec.kp, kv=rec.kv)), ("identified", act.dynamics),
                      ("truth", load_actuators(f["truth"]).dynamics)):
        for dl in sorted({0.0, delay}):
            held[f"{name}, delay {1e3 * dl:.0f} ms"] = _replay_rms(hrec, dyn, joints, dl)
    # what a task with these gains loads (copskin/tasks/base.py: dynamics_for_gains(cfg.kp, cfg.kv, cfg.actuators))
    import warnings

    from copskin.sysid.actuators import dynamics_for_gains

    lookup = {}
    for name in ("nodelay", "act"):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            dyn_t, src = dynamics_for_gains(rec.kp, rec.kv, paths=[f[name]])
        lookup[name] = {"source": None if src is None else str(src), "kp": dyn_t.per_joint()["kp"][cols].tolist(),
                        "warnings": [str(w.message) for w in caught]}
    result = {"task_lookup": lookup, "joints": joints, "commands": {k: {"exit": rc, "seconds": s} for k, (rc, s) in runs.items()},
              "files": f, "fit_nodelay": {k: nod.fit.get(k) for k in ("status", "rejected", "rms_before_mrad",
                                                                       "rms_after_mrad", "noise_mrad", "rollouts")},
              "fit_delay": {k: act.fit.get(k) for k in ("status", "rms_before_mrad", "rms_after_mrad", "noise_mrad",
                                                        "rollouts", "command_delay_s", "delay_scan")},
              "errors_pct": table, "heldout": {"noise_mrad": hnoise, "rms_mrad": held, "trial": int(args.trial) + 1, "plan": HELDOUT},
              "trial": int(args.trial)}
    out = Path(args.out) / f"world_sysid_{tag}.json"
    out.write_text(json.dumps(result, indent=1, default=float))
    print(f"wrote {out}")
    # markdown
    print("\n| model | joint | kp err % | kv+damping err % | friction loss err % |\n|---|---|---|---|---|")
    for name, rows in table.items():
        for j, e in rows.items():
            print(f"| {name} | {j} | {e['kp']:+.1f} | {e['kv+damping']:+.1f} | {e['frictionloss']:+.1f} |")
    print(f"\nheld-out recording (noise floor {hnoise:.3f} mrad): " + ", ".join(
        f"{k}: {v:.3f} mrad" for k, v in held.items()))


if __name__ == "__main__":
    main()
