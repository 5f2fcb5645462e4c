"""Why an insertion policy fails: per trial, how its first episode ended (docs/results.md).

    python experiments/insertion_failures.py RUN [--checkpoint CK] [--trials 10] [--json OUT] [--set K=V]

Runs the protocol's nominal condition (one batch of ``trials`` environments per shape, the
evaluation seeds of ``copskin eval``, the 30 s cap, deterministic policy) and classifies the end
of each first episode: ``success``; ``released`` (fewer than 2 tip pads for 0.25 s);
``dropped`` (grasp pivot 5 cm off); ``tilted`` (> 1 rad), read from the last state before the end. With it, per trial: the
yaw error to the hole at the start and at the end (rad, :meth:`InsertionTask.yaw_error`), the
head's sideways offset from the hole's axis (mm) and the peg's tilt (rad) at the start, the
lowest goal distance reached (mm) and the end time (s). Prints a table per shape.
"""

from __future__ import annotations

import argparse
import collections
import json
import math
from pathlib import Path

import torch
import yaml

from copskin.rl.protocol import EVAL_SEED_OFFSET, protocol_for
from copskin.rl.runner import RunConfig, base_env, latest_checkpoint, load_policy, make_env
from copskin.tasks import shapes as S
from copskin.tasks.insertion import peg_left_grasp, released
from copskin.tasks.quat import peg_tilt


def reasons(task) -> list[str]:
    """Per environment, the failure its live state is heading to (the task's own tests of
    :meth:`InsertionTask.dropped` at 0.8 of their thresholds, and the release one step on):
    ``tilted``, ``dropped``, ``released`` or ``other``."""
    cfg = task.cfg
    tilted = peg_tilt(task.peg_quat()) > 0.8 * cfg.drop_tilt
    far = peg_left_grasp(task.peg_pos(), task.peg_quat(), task.pivot_p, task.palm_pos, task.palm_quat, task.hold_b,
                         0.8 * cfg.drop_distance, math.inf)
    rel = released(task.unheld_steps + 1, task.control_dt, cfg.release_s)
    return ["tilted" if t else "dropped" if f else "released" if r else "other"
            for t, f, r in zip(tilted.tolist(), far.tolist(), rel.tolist())]


def run_shape(run_dir, ckpt, shape: str, trials: int, seed_offset: int, overrides: dict | None = None) -> list[dict]:
    cfg = RunConfig.load(Path(run_dir) / "run.yaml")
    cap = protocol_for("insertion", task_overrides=cfg.task_overrides).eval_cap_s
    env = make_env(cfg, seed_offset=seed_offset, num_envs=trials, **{**(overrides or {}), "shape": shape,
                                                                              "episode_s": cap})
    _, _, _, policy = load_policy(run_dir, ckpt, env=env)
    task = base_env(env)
    E = task.num_envs
    yaw0 = task.yaw_error().clone()
    xy0 = task.goal_vector()[:, :2].norm(dim=-1).clone()
    tilt0 = peg_tilt(task.peg_quat()).clone()
    dmin = task.goal_vector().norm(dim=-1).clone()
    done = torch.zeros(E, dtype=torch.bool)
    rec = [None] * E
    policy.reset()
    obs = env.get_observations()
    with torch.inference_mode():
        for step in range(int(task.max_episode_length) + 1):
            obs, _, dones, _ = env.step(policy(obs))
            dones = dones.bool()
            for i in torch.nonzero(dones & ~done).flatten().tolist():
                # the task has auto-reset i: its outcome was kept in last_success; the failure's
                # reason is the one its last live state was heading to (recorded below)
                rec[i] = {**(rec[i] or {}), "end_s": (step + 1) * task.control_dt,
                          "success": bool(task.last_success[i])}
            live = ~done & ~dones
            dmin = torch.where(live, torch.minimum(dmin, task.goal_vector().norm(dim=-1)), dmin)
            if bool(live.any()):
                why = reasons(task)
                yaw = task.yaw_error()
                for i in torch.nonzero(live).flatten().tolist():
                    rec_live = {"reason_next": why[i], "yaw_end": float(yaw[i])}
                    rec[i] = rec_live if rec[i] is None else {**rec[i], **rec_live}
            done |= dones
            policy.reset(dones)
            if bool(done.all()):
                break
    out = []
    for i in range(E):
        r = rec[i] or {}
        out.append({"shape": shape, "success": bool(r.get("success", False)), "end_s": r.get("end_s", math.nan),
                    "yaw_start": float(yaw0[i]), "xy_start_mm": 1e3 * float(xy0[i]), "tilt_start": float(tilt0[i]),
                    "yaw_end": r.get("yaw_end", math.nan), "dmin_mm": 1e3 * float(dmin[i]), "state_before_end": r.get("reason_next", "")})
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run")
    p.add_argument("--checkpoint", default=None)
    p.add_argument("--trials", type=int, default=10)
    p.add_argument("--json", default=None)
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="task override (YAML value), e.g. --set randomization.hand_pos=0")
    a = p.parse_args(argv)
    torch.set_num_threads(1)
    over = {k: yaml.safe_load(v) for k, v in (kv.split("=", 1) for kv in a.set)}
    ckpt = Path(a.checkpoint) if a.checkpoint else latest_checkpoint(a.run)
    rows = []
    for k, shape in enumerate(S.SHAPES):
        rows += run_shape(a.run, ckpt, shape, a.trials, EVAL_SEED_OFFSET + k, over)
        sh = [r for r in rows if r["shape"] == shape]
        ok = sum(r["success"] for r in sh)
        fails = [r for r in sh if not r["success"]]
        print(f"{shape:9s} success {ok}/{len(sh)}  |yaw0| ok {_m([abs(r['yaw_start']) for r in sh if r['success']])}"
              f" fail {_m([abs(r['yaw_start']) for r in fails])}  fail end_s {_m([r['end_s'] for r in fails])}"
              f"  xy0 mm ok {_m([r['xy_start_mm'] for r in sh if r['success']])} fail {_m([r['xy_start_mm'] for r in fails])}"
              f"  tilt0 ok {_m([r['tilt_start'] for r in sh if r['success']])} fail {_m([r['tilt_start'] for r in fails])}"
              f"  fail |yaw_end| {_m([abs(r['yaw_end']) for r in fails])}  fail dmin mm {_m([r['dmin_mm'] for r in fails])}"
              f"  before end: {sorted(collections.Counter(r['state_before_end'] for r in fails).items())}")
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=1))
    return 0


def _m(x) -> str:
    x = [v for v in x if not math.isnan(v)]
    return f"{sum(x) / len(x):5.2f}" if x else "  -  "


if __name__ == "__main__":
    raise SystemExit(main())
