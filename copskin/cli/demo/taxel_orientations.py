"""The calibration stage of ``copskin demo``: a small simulated recording with hidden taxel
rotations (MuJoCo presses, readings by the CoP mapping from MuJoCo's contact, as the paper's
simulation makes them), the torque-based fit (Adam + the joint refinement), and its
before/after orientation error and torque residual; plus the same fit on readings from an
independent elastic-layer response, for contrast.

Both go through what ``copskin calibrate fit`` does
(:func:`~copskin.calibration.validation.select_and_fit`): the candidate mappings are judged on
held-out contact frames, and when none is accepted the demo reports the nominal rotations that
``fit`` would write (with ``status: rejected``), not the rejected fit — the demo never shows a
result the tool would refuse."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from copskin.calibration.plots import plot_loss, plot_taxel_errors

__all__ = ["demo_stage"]


def demo_stage(out_dir: Path, console, module: str = "index_tip", samples: int = 600, seed: int = 0,
               folds: int = 3) -> dict:
    """Collect ``samples`` simulated presses on ``module`` (hidden offsets ≤ 30°, 2 mN·m torque
    noise, 5 mN taxel noise, readings by ``cop_to_taxels``), fit, print and return the numbers; writes
    ``calibration_loss.png`` and ``calibration_taxels.png`` to ``out_dir``."""
    import torch
    from rich.table import Table

    from copskin.calibration.collect import CollectConfig, collect
    from copskin.calibration.problem import prepare

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(1)
    col = collect(CollectConfig(module=module, samples=samples, seed=seed, response="cop"))
    prob = prepare(col.recording)
    row = _judged(prob, col.true_rotations, seed, folds)
    sel, res = row["selection"], row["selection"].result
    table = Table(title=f"{module}: taxel orientations from joint torques ({prob.num_samples} simulated presses)")
    for c in ("", "median (deg)", "p95 (deg)", "max (deg)", "torque RMS (mN·m)"):
        table.add_column(c, justify="right" if c else "left")
    e0 = row["nominal"]
    table.add_row("nominal rotations", f"{np.median(e0):.2f}", f"{np.percentile(e0, 95):.2f}", f"{e0.max():.2f}",
                  "-" if res is None else f"{res.rms_nominal * 1e3:.2f}")
    e1 = row["written"]
    table.add_row(f"fitted ({row['verdict']})", f"{np.median(e1):.2f}", f"{np.percentile(e1, 95):.2f}",
                  f"{e1.max():.2f}", row["rms"])
    # the same fit on readings made by an independent elastic-layer response (synthetic contacts,
    # exact Jacobians): what the fit does when the sensor does not behave like the mapping
    from copskin.calibration.synthetic import synthetic_recording

    srec, s_true, kin = synthetic_recording(module, T=prob.num_samples, idle=60, response="kernel",
                                            tau_noise=0.002, taxel_noise=0.005, seed=seed)
    srow = _judged(prepare(srec, kinematics=kin), s_true, seed, folds)
    es = srow["written"]
    table.add_row(f"[dim]elastic layer* ({srow['verdict']})[/dim]", f"{np.median(es):.2f}",
                  f"{np.percentile(es, 95):.2f}", f"{es.max():.2f}", srow["rms"])
    console.print(table)
    ssel = srow["selection"]
    console.print("* readings from an independent elastic-layer response instead of the CoP mapping (synthetic "
                  "contacts, exact Jacobians). Both rows are judged as `copskin calibrate fit` judges them, on "
                  "held-out contact frames; a rejected fit shows the nominal rotations the tool writes then "
                  "(status 'rejected', exit 3), never the rejected rotations (docs/calibration.md)")
    for name, r in (("CoP-mapping", row), ("elastic-layer", srow)):
        if not r["selection"].accepted:
            console.print(f"[yellow]{name} readings: rejected: {r['selection'].reasons()}[/yellow]")
    if res is not None:
        for w in res.warnings():
            console.print(f"[yellow]warning: {w}[/yellow]")
        console.print(f"fit {res.seconds:.2f} s; flagged taxels {res.flagged or 'none'}; torque noise 2.00 mN·m")
        plot_loss(res, out_dir / "calibration_loss.png")
        plot_taxel_errors(res, out_dir / "calibration_taxels.png", col.true_rotations)
    return {"module": module, "samples": prob.num_samples, "nominal_median_deg": float(np.median(e0)),
            "accepted": sel.accepted, "fitted_median_deg": float(np.median(e1)),
            "fitted_p95_deg": float(np.percentile(e1, 95)),
            "rms_nominal": None if res is None else res.rms_nominal, "rms_after": None if res is None else res.rms_after,
            "flagged": None if res is None else res.flagged, "fit_seconds": None if res is None else res.seconds,
            "warnings": [] if res is None else res.warnings(),
            "chosen": sel.chosen, "elastic_accepted": ssel.accepted, "elastic_chosen": ssel.chosen,
            "elastic_nominal_median_deg": float(np.median(srow["nominal"])),
            "elastic_median_deg": float(np.median(es)), "elastic_p95_deg": float(np.percentile(es, 95))}


def _judged(prob, truth, seed: int, folds: int) -> dict:
    """What ``copskin calibrate fit`` makes of ``prob``: the held-out selection, the orientation
    errors (deg) of the nominal rotations and of the rotations it would write (the fit when
    accepted, else the nominal ones), a verdict and the torque RMS text of the table."""
    from copskin.calibration.orientation import FitConfig, orientation_errors_deg
    from copskin.calibration.validation import select_and_fit

    sel = select_and_fit(prob, FitConfig(seed=seed), folds=folds, seed=seed)
    nominal = orientation_errors_deg(prob.array.rotations_np, truth)
    if sel.accepted:
        r = sel.result
        return {"selection": sel, "nominal": nominal, "written": orientation_errors_deg(r.rotations, truth),
                "verdict": f"accepted: {sel.chosen}",
                "rms": f"{r.rms_nominal * 1e3:.2f} → {r.rms_after * 1e3:.2f}"}
    return {"selection": sel, "nominal": nominal, "written": nominal, "verdict": "rejected → nominal",
            "rms": "-"}
