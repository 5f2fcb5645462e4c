"""What the taxel round trip does to the contacts the tasks actually make (issues 14, 15, 18).

Policies train on the simulator's contact-sensor CoP; on a skin (and in the emulator) the CoP
is estimated from taxels. For the contacts of real episodes (zero action: the balance plate
on the fingertips, the grasped insertion peg) this script sends each active module's
simulated CoP through ``cop_to_taxels`` → ``taxels_to_cop`` (the ``round_trip`` observation
option) with both estimators and reports, per task, over all active fingertip contacts:

* ``force ratio``: ‖normal-only estimated force‖ / ‖the simulator's normal-only force‖;
* ``point shift`` (mm): ‖estimated point − simulated point‖;
* ``angle`` (deg): between the estimated and the simulated normal-only force directions;
* ``beyond`` (mm): how far the simulated point lies from the nearest taxel (the sensing area).

Usage: ``python experiments/roundtrip_contacts.py [--envs 32] [--steps 40] [--out FILE.json]``.
Numbers in docs/results.md ("The taxel round trip at the tasks' contacts") come from this
script with its defaults.
"""

from __future__ import annotations

import argparse
import json
import math

import torch

from copskin import tasks
from copskin.tactile.multi import MultiCoPModel


def _normal_only(res):
    return res.normal_force()


def collect(task: str, envs: int, steps: int, seed: int, overrides: dict) -> dict[str, torch.Tensor]:
    """Active contacts ``force (K, 3)``, ``point (K, 3)``, ``module (K,)`` of ``steps`` control
    steps of zero action (after the first 5), observed modules only, sensor frames."""
    env = tasks.make(task, num_envs=envs, seed=seed, **overrides)
    env.reset()
    pipe = env.obs_pipe
    zero = torch.zeros(envs, env.num_actions)
    F, P, M = [], [], []
    for k in range(steps + 5):
        env.step(zero)
        if k < 5:
            continue
        c = env.contact
        a = c.active
        idx = a.nonzero()
        F.append(c.force[a])
        P.append(c.point[a])
        M.append(idx[:, 1])
    return {"force": torch.cat(F), "point": torch.cat(P), "module": torch.cat(M), "modules": list(pipe.modules),
            "arrays": pipe.cop_model.arrays}


def measure(data, method: str) -> dict:
    """Round-trip errors of the collected contacts with one estimator."""
    model = MultiCoPModel(data["arrays"], method=method)
    n_mod = len(data["modules"])
    out = {"force_ratio": [], "point_shift_mm": [], "angle_deg": [], "beyond_mm": [], "lost": 0, "module": []}
    for m in range(n_mod):
        sel = data["module"] == m
        if not bool(sel.any()):
            continue
        f = data["force"][sel].to(torch.float64)
        p = data["point"][sel].to(torch.float64)
        # one module at a time: the others see no force
        force = torch.zeros(len(f), n_mod, 3, dtype=torch.float64)
        point = torch.zeros(len(f), n_mod, 3, dtype=torch.float64)
        force[:, m], point[:, m] = f, p
        taxels = model.cop_to_taxels(force, point)
        est = model.taxels_to_cop(taxels)
        fe, pe, act = _normal_only(est)[:, m], est.point[:, m], est.active[:, m]
        out["lost"] += int((~act).sum())
        fe, pe, f, p = fe[act], pe[act], f[act], p[act]
        nf, ne = f.norm(dim=-1), fe.norm(dim=-1)
        cos = (f * fe).sum(-1) / (nf * ne).clamp_min(1e-12)
        pos = data["arrays"][m].positions.to(torch.float64)
        out["force_ratio"] += (ne / nf.clamp_min(1e-12)).tolist()
        out["point_shift_mm"] += ((pe - p).norm(dim=-1) * 1e3).tolist()
        out["angle_deg"] += torch.rad2deg(torch.arccos(cos.clamp(-1, 1))).tolist()
        out["beyond_mm"] += (torch.cdist(p, pos).min(-1).values * 1e3).tolist()
        out["module"] += [data["modules"][m]] * int(act.sum())
    return out


def _q(x, q):
    t = torch.tensor(x, dtype=torch.float64)
    return float(t.quantile(q)) if len(t) else math.nan


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--envs", type=int, default=32)
    p.add_argument("--steps", type=int, default=40)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=None, help="write the summary JSON here")
    a = p.parse_args(argv)
    summary = {}
    print("| task | estimator | contacts | lost | force ratio (p10/median/p90) | point shift mm (median/p90) "
          "| angle deg (p10/median/p90) | simulated point to nearest taxel mm (median) |")
    print("|---|---|---:|---:|---|---|---|---|")
    for task, over in (("balance", {}), ("insertion", {})):
        data = collect(task, a.envs, a.steps, a.seed, over)
        for method in ("paper", "refined"):
            r = measure(data, method)
            row = {"contacts": len(r["force_ratio"]) + r["lost"], "lost": r["lost"],
                   **{f"{k}_{n}": _q(r[k], q) for k in ("force_ratio", "point_shift_mm", "angle_deg", "beyond_mm")
                      for n, q in (("p10", 0.1), ("median", 0.5), ("p90", 0.9))}}
            summary[f"{task}/{method}"] = row
            print(f"| {task} | {method} | {row['contacts']} | {row['lost']} | {row['force_ratio_p10']:.2f} / "
                  f"{row['force_ratio_median']:.2f} / {row['force_ratio_p90']:.2f} | {row['point_shift_mm_median']:.2f} / "
                  f"{row['point_shift_mm_p90']:.2f} | {row['angle_deg_p10']:.1f} / {row['angle_deg_median']:.1f} / "
                  f"{row['angle_deg_p90']:.1f} | {row['beyond_mm_median']:.2f} |")
    if a.out:
        from copskin.io.files import atomic_write_text

        atomic_write_text(a.out, json.dumps(summary, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
