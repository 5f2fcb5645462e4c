"""The actuator-identification stage of ``copskin demo``.

A simulated hand with hidden per-joint stiffness, damping and friction (different for every
joint) plays the index finger's probe plan (steps, slow ramps, chirps); its joint angles are
recorded with 1 mrad noise; least squares identifies the 12 parameters from that recording
alone. Printed: recovered vs true values and errors, the trajectory RMS before and after;
written: ``sysid_fit.png`` (recorded vs simulated trajectories per probe type) to ``out_dir``.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from copskin.sysid.identify import fit
from copskin.sysid.plot import plot_fit
from copskin.sysid.probes import make_plan
from copskin.sysid.simulate import hidden_dynamics, simulate_recording

__all__ = ["demo_stage"]


def demo_stage(out_dir: Path, console, joints: str = "index", budget: int = 300, noise: float = 1e-3,
               seed: int = 1, probe_overrides: dict | None = None) -> dict:
    """Run the stage; return ``{rms_before_mrad, rms_after_mrad, rollouts, seconds, max_err_pct}``
    (``max_err_pct``: the worst absolute error per parameter name, in %)."""
    from rich.table import Table

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    plan = make_plan(joints=joints, kp=3.0, kv=0.1, **(probe_overrides or {}))
    true = hidden_dynamics(plan.config.kp, plan.config.kv, seed=seed)
    rec = simulate_recording(plan, true, noise=noise, seed=seed + 1)
    res = fit(rec, method="lsq", budget=budget)
    vals, tv = res.values(), res.space.values(true)
    err = 100 * (vals / tv - 1)
    table = Table(title=f"least squares on a simulated recording ({plan.duration:.0f} s of probes, "
                        f"{noise * 1e3:g} mrad noise): identified vs hidden")
    table.add_column("joint", no_wrap=True)
    for n in res.space.names:
        table.add_column(f"{n} true", justify="right", no_wrap=True)
        table.add_column("found", justify="right", no_wrap=True)
        table.add_column("err %", justify="right", no_wrap=True)
    for i, j in enumerate(res.space.joints):
        cells = []
        for k in range(len(res.space.names)):
            cells += [f"{tv[i, k]:.4g}", f"{vals[i, k]:.4g}", f"{err[i, k]:+.2f}"]
        table.add_row(j, *cells)
    console.print(table)
    console.print(f"trajectory RMS {res.rms_before_mrad:.2f} mrad (nominal) → {res.rms_after_mrad:.2f} mrad "
                  f"(noise {noise * 1e3:g} mrad), {res.rollouts} rollouts, {res.seconds:.1f} s")
    plot_fit(rec, res.nominal, res.dynamics, out_dir / "sysid_fit.png",
             title="actuator identification (simulated hand, hidden parameters): before / after")
    worst = {n: float(np.abs(err[:, k]).max()) for k, n in enumerate(res.space.names)}
    return {"rms_before_mrad": res.rms_before_mrad, "rms_after_mrad": res.rms_after_mrad, "rollouts": res.rollouts,
            "seconds": time.perf_counter() - t0, "max_err_pct": worst}
