"""The hand's stage of ``copskin demo``: one simulated press per XELA module, CoP vs applied.

Every one of the 18 modules is pressed once, all in one ``mujoco.batch`` (one simulation per
module): a 4 mm probe sphere pushes along the pad's inward normal with a known force
(0.5–2 N, varied over the modules) at a point of the taxel area; once it rests, the module's
netforce contact sensor gives the simulated CoP. Reported per module: applied force, the
simulated CoP force (full 3D, and its normal-only component as observations use it), the
force error ``100 ‖f_sim − F n‖ / F`` and the point error to the planned contact point (mm).
A figure ``hand_presses.png`` (applied vs simulated force, point errors) goes to ``out_dir``,
and ``hand.png`` (the render) too when an offscreen GL backend is available.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from copskin.robot.hand_data import MODULE_ORDER, MODULE_PLACEMENTS
from copskin.sim import probe
from copskin.sim.contact import SimCoP

__all__ = ["demo_stage", "demo_targets"]


def demo_targets() -> list[tuple[str, float, float, float]]:
    """One press per module ``(module, u, v, force N)``: off-centre points, forces 0.5–2 N."""
    out = []
    for i, m in enumerate(MODULE_ORDER):
        force = 0.5 + 1.5 * (i % 4) / 3.0
        if MODULE_PLACEMENTS[m].kind == "tip":
            u, v = 0.25 * ((i % 3) - 1), 0.15
        else:
            u, v = 0.4 * ((i % 3) - 1), 0.3 * ((i % 2) * 2 - 1)
        out.append((m, u, v, force))
    return out


def demo_stage(out_dir: Path, console) -> list[dict]:
    """Press each module once in simulation; print a rich table; return the rows
    ``{module, applied_N, sim_N, sim_normal_N, force_err_pct, point_err_mm}``."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    from rich.table import Table

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    targets = demo_targets()
    res = probe.press(targets)
    normal = np.linalg.norm(_normal_force(res), axis=-1)
    rows = []
    for i in range(len(targets)):
        r = res.row(i)
        k = res.modules.index(r["module"])
        rows.append(dict(module=r["module"], applied_N=r["applied_N"], sim_N=r["sim_N"],
                         sim_normal_N=float(normal[i, k]), force_err_pct=r["force_err_pct"],
                         point_err_mm=r["point_err_mm"], other_active=r["other_active"]))
    table = Table(title="one simulated press per module: MuJoCo netforce CoP vs applied force")
    table.add_column("module", no_wrap=True)
    for col in ("applied N", "sim N", "normal N", "F err %", "p err mm"):
        table.add_column(col, justify="right", no_wrap=True)
    for r in rows:
        table.add_row(r["module"], f"{r['applied_N']:.2f}", f"{r['sim_N']:.3f}", f"{r['sim_normal_N']:.3f}",
                      f"{r['force_err_pct']:.2f}", f"{r['point_err_mm']:.3f}")
    console.print(table)
    worst_f = max(r["force_err_pct"] for r in rows)
    worst_p = max(r["point_err_mm"] for r in rows)
    console.print(f"worst force error {worst_f:.2f} %, worst point error {worst_p:.3f} mm; "
                  f"cross-talk between modules: {sum(r['other_active'] for r in rows)} reports")
    _figure(rows, out_dir / "hand_presses.png")
    try:
        from copskin.sim.render import gl_backend_error, render_presses

        err = gl_backend_error()
        if err is None:
            render_presses(out_dir / "hand.png")
        else:
            console.print(f"[yellow]hand render skipped: {err}[/yellow]")
    except Exception as exc:  # rendering is optional
        console.print(f"[yellow]hand render skipped: {exc}[/yellow]")
    return rows


def _normal_force(res) -> np.ndarray:
    return SimCoP(res.model, normal_only=True).from_batch(res.batch).force


def _figure(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    applied = np.array([r["applied_N"] for r in rows])
    sim = np.array([r["sim_normal_N"] for r in rows])
    perr = np.array([r["point_err_mm"] for r in rows])
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    a.plot([0, 2.2], [0, 2.2], "k--", lw=0.8)
    a.scatter(applied, sim, s=18)
    a.set_xlabel("applied force (N)")
    a.set_ylabel("simulated CoP normal force (N)")
    a.set_title("force: MuJoCo netforce sensor vs applied")
    b.bar(range(len(rows)), perr)
    b.set_xticks(range(len(rows)), [r["module"] for r in rows], rotation=80, fontsize=7)
    b.set_ylabel("point error (mm)")
    b.set_title("CoP point vs planned contact point")
    fig.tight_layout()
    tmp = path.with_name(path.name + ".tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    os.replace(tmp, path)
