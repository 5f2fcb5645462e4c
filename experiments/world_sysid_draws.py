"""The spread of the world-hand fit over noise draws, on the short recording of
``tests/hardware/test_playback.py`` (index_1, a step and a ramp, 2.5 s): the basis of that
test's 3 % tolerance on kp and kv + damping (docs/world.md).

For world trials 0..N-1 (the joint-noise draw): ``sysid record --world emulator`` of the plan
(``copskin.hardware.playback``), then lsq (budget 40) told the 20 ms latency; prints the errors
against the world's truth (kp 2.55, kv + damping 0.13 + 0.15, friction loss 0.02) and the
residual over the noise floor, and writes ``OUT`` (JSON).

Usage: ``PYTHONPATH=. python experiments/world_sysid_draws.py [--draws 10]
[--out experiments/results/world_sysid_draws.json]``
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--draws", type=int, default=10)
    ap.add_argument("--out", default="experiments/results/world_sysid_draws.json")
    args = ap.parse_args()

    from copskin.hardware.playback import hand_world, play_plan, world_truth
    from copskin.hardware.world import WorldHand
    from copskin.hardware.world_config import WorldConfig, default_world_path
    from copskin.sysid.identify import fit
    from copskin.sysid.probes import make_plan
    from copskin.sysid.recording import SysidRecording

    short = dict(settle=0.3, step_hold=0.3, ramp_amplitude=0.2, ramp_rate=0.4, chirp_duration=1.5, chirp_f1=3.0,
                 step_amplitude=0.2)  # the plan of tests/hardware/test_playback.py
    plan = SysidRecording.from_plan(make_plan(joints="index_1", kinds=("step", "ramp"), kp=3.0, kv=0.1, **short))
    cfg = WorldConfig.load(default_world_path())
    t = world_truth(cfg, 3.0, 0.1).per_joint()
    kp0, c0, fl0 = t["kp"][1], t["kv"][1] + t["damping"][1], t["frictionloss"][1]
    rows = []
    for trial in range(args.draws):
        w = hand_world(cfg, plan.kp, plan.kv, plan.q_target[0], trial=trial)
        rec = play_plan(plan, WorldHand(w), w.clock, w.sleep)
        r = fit(rec, method="lsq", budget=40, threads=2, command_delay=0.02, samples="probed")  # as when measured
        kp, kv, fl = r.values()[0]
        row = {"trial": trial, "kp_err_pct": 100 * (kp / kp0 - 1), "kv_damping_err_pct": 100 * ((kv + 0.1) / c0 - 1),
               "frictionloss_err_pct": 100 * (fl / fl0 - 1), "residual_over_noise": r.rms_after_mrad / r.noise_mrad,
               "noise_mrad": r.noise_mrad, "rejected": bool(r.rejections())}
        rows.append(row)
        print(" ".join(f"{k} {v:+.2f}" if isinstance(v, float) else f"{k} {v}" for k, v in row.items()), flush=True)
    worst = {k: max(abs(r[k]) for r in rows) for k in ("kp_err_pct", "kv_damping_err_pct", "frictionloss_err_pct")}
    print("worst |error| %:", {k: round(v, 2) for k, v in worst.items()})
    Path(args.out).write_text(json.dumps({"draws": rows, "worst_abs_pct": worst}, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
