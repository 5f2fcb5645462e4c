"""The calibration stage of ``copskin demo``: a small simulated recording with hidden taxel
rotations (MuJoCo presses, readings by the CoP mapping from MuJoCo's contact, as the paper's
simulation makes them), the torque-based fit (Adam + the joint refinement), and its
before/after orientation error and torque residual; plus the same fit on readings from an
independent elastic-layer response, for contrast (≈ 25 s on the shared 2-core machine with
600 samples)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .plots import plot_loss, plot_taxel_errors

__all__ = ["demo_stage"]


def demo_stage(out_dir: Path, console, module: str = "index_tip", samples: int = 600, seed: int = 0) -> dict:
    """Collect ``samples`` simulated presses on ``module`` (hidden offsets ≤ 30°, 2 mN·m torque
    noise, 5 mN taxel noise, readings by ``cop_to_taxels``), fit, print and return the numbers; writes
    ``calibration_loss.png`` and ``calibration_taxels.png`` to ``out_dir``."""
    import torch
    from rich.table import Table

    from .collect import CollectConfig, collect
    from .orientation import FitConfig, fit_orientations, orientation_errors_deg
    from .problem import prepare

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(1)
    col = collect(CollectConfig(module=module, samples=samples, seed=seed, response="cop"))
    prob = prepare(col.recording)
    res = fit_orientations(prob, FitConfig(seed=seed))
    e0 = orientation_errors_deg(res.nominal_rotations, col.true_rotations)
    e1 = orientation_errors_deg(res.rotations, col.true_rotations)
    table = Table(title=f"{module}: taxel orientations from joint torques ({prob.num_samples} simulated presses)")
    for c in ("", "median (deg)", "p95 (deg)", "max (deg)", "torque RMS (mN·m)"):
        table.add_column(c, justify="right" if c else "left")
    table.add_row("nominal rotations", f"{np.median(e0):.2f}", f"{np.percentile(e0, 95):.2f}", f"{e0.max():.2f}",
                  f"{res.rms_nominal * 1e3:.2f}")
    table.add_row("fitted", f"{np.median(e1):.2f}", f"{np.percentile(e1, 95):.2f}", f"{e1.max():.2f}",
                  f"{res.rms_after * 1e3:.2f}")
    # the same fit on readings made by an independent elastic-layer response (synthetic contacts,
    # exact Jacobians): what the fit does when the sensor does not behave like the mapping
    from .synthetic import synthetic_recording

    srec, s_true, kin = synthetic_recording(module, T=prob.num_samples, idle=60, response="kernel",
                                            tau_noise=0.002, taxel_noise=0.005, seed=seed)
    sres = fit_orientations(prepare(srec, kinematics=kin), FitConfig(seed=seed))
    es = orientation_errors_deg(sres.rotations, s_true)
    table.add_row("[dim]elastic-layer readings*[/dim]", f"{np.median(es):.2f}", f"{np.percentile(es, 95):.2f}",
                  f"{es.max():.2f}", f"{sres.rms_nominal * 1e3:.2f} → {sres.rms_after * 1e3:.2f}")
    console.print(table)
    model = sres.joint.get("model", "adam only")
    console.print(f"* readings from an independent elastic-layer response instead of the CoP mapping (synthetic "
                  f"contacts, exact Jacobians): the CoP mapping does not explain them, and the fit used the "
                  f"'{model}' readings' model{'' if not sres.warnings() else ', with warnings'} "
                  f"(docs/calibration.md)")
    for w in res.warnings():
        console.print(f"[yellow]warning: {w}[/yellow]")
    console.print(f"fit {res.seconds:.2f} s; flagged taxels {res.flagged or 'none'}; torque noise 2.00 mN·m")
    plot_loss(res, out_dir / "calibration_loss.png")
    plot_taxel_errors(res, out_dir / "calibration_taxels.png", col.true_rotations)
    return {"module": module, "samples": prob.num_samples, "nominal_median_deg": float(np.median(e0)),
            "fitted_median_deg": float(np.median(e1)), "fitted_p95_deg": float(np.percentile(e1, 95)),
            "rms_nominal": res.rms_nominal, "rms_after": res.rms_after, "flagged": res.flagged,
            "fit_seconds": res.seconds, "warnings": res.warnings(),
            "elastic_median_deg": float(np.median(es)), "elastic_p95_deg": float(np.percentile(es, 95))}
