"""The development numbers of the ``symmetric`` readings' model (docs/calibration.md, "The
symmetric readings' model"), on the project's OWN layers only (``response.py``'s ``kernel`` and
``boussinesq``; never the half-space of tests/calibration/halfspace.py).

``--part fit``: ``fit_symmetric`` from the nominal rotations on ``synthetic_recording`` (seed 1,
2 mN·m / 5 mN noise): median / p95 / max orientation error (deg), reduced χ², and the in-sample
torque RMS over the noise of the held-out predictors (readings-only force; readings' direction
with the torques' magnitude, against σ√(3/4)). ``--part basis``: the least-squares residual of the
basis (the current one, and with ``Z_ORDERS = 1``: no offset from the tangent plane) against
noise-free readings at the true loads and points (300 loads, seed 3).

    PYTHONPATH=. python benchmarks/calibration_symmetric_dev.py [--part fit basis]
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np
import torch


def fit_part():
    from copskin.calibration.joint import JointConfig
    from copskin.calibration.joint_stage import symmetric_predict
    from copskin.calibration.orientation import orientation_errors_deg
    from copskin.calibration.problem import prepare
    from copskin.calibration.symmetric import fit_symmetric, solve_frames
    from copskin.calibration.synthetic import synthetic_recording

    print("| module | layer | frames | nominal | symmetric fit | χ² | held-out predictors in sample: readings-only / direction | s |")
    print("|---|---|---|---|---|---|---|---|")
    for module, resp, T in (("index_middle", "boussinesq", 400), ("index_middle", "kernel", 400),
                            ("index_tip", "boussinesq", 600), ("index_tip", "kernel", 600)):
        rec, Rt, kin = synthetic_recording(module, T=T, idle=T // 10, response=resp, tau_noise=0.002,
                                           taxel_noise=0.005, seed=1)
        prob = prepare(rec, kinematics=kin)
        e0 = orientation_errors_deg(prob.array.rotations_np, Rt)
        t0 = time.perf_counter()
        res = fit_symmetric(prob, prob.array.rotations, JointConfig(iterations=40))
        wall = time.perf_counter() - t0
        e = orientation_errors_deg(res.rotations.numpy(), Rt)
        f, p = solve_frames(prob, res.rotations, res.coef, res.gains, res.taxel_noise)
        C = kin.torque_maps(prob.q, p.numpy())
        tau = prob.tau.numpy()
        full = np.sqrt(((np.einsum("skj,sj->sk", C, f.numpy()) - tau) ** 2).mean()) / res.tau_noise
        dirn = np.sqrt(((symmetric_predict(prob, res.rotations, res.coef, res.gains, res.taxel_noise) - tau) ** 2)
                       .mean()) / (res.tau_noise * np.sqrt(0.75))
        print(f"| {module} | {resp} | {T} | {np.median(e0):.2f} | {np.median(e):.2f} / {np.percentile(e, 95):.2f} / "
              f"{e.max():.2f} | {res.chi2:.2f} | {full:.2f}x / {dirn:.2f}x | {wall:.1f} |", flush=True)


def basis_part():
    import copskin.calibration.symmetric as sym
    from copskin.calibration.response import ElasticLayer, elastic_taxel_forces
    from copskin.tactile import xela
    from copskin.tactile.surface import idw_normal

    for module in ("index_tip", "index_middle"):
        arr = xela.allegro_right()[module]
        g = torch.Generator().manual_seed(3)
        T = 300
        p = arr.sample_surface(T, g)
        n = idw_normal(p, arr.positions, arr.normals, 1e-7)
        t = torch.randn(T, 3, generator=g, dtype=torch.float64)
        t = t - n * (t * n).sum(-1, keepdim=True)
        t = t / t.norm(dim=-1, keepdim=True) * (0.5 * torch.rand(T, 1, generator=g, dtype=torch.float64))
        F = (0.3 + 1.7 * torch.rand(T, 1, generator=g, dtype=torch.float64)) * (n + t)
        pos, nrm = arr.geometry(torch.float64)
        for kind in ("kernel", "boussinesq"):
            fs = elastic_taxel_forces(F, p, n, arr, ElasticLayer(kind=kind))
            for zo in (1, sym.Z_ORDERS):
                saved, sym.Z_ORDERS = sym.Z_ORDERS, zo
                try:
                    B = sym.basis_forces(p, F, pos, nrm, float(arr.pitch))
                finally:
                    sym.Z_ORDERS = saved
                A = B.reshape(-1, B.shape[-1])
                c = torch.linalg.lstsq(A, fs.reshape(-1), driver="gelsd").solution
                r = (A @ c - fs.reshape(-1)).reshape(fs.shape)
                print(f"{module} {kind:10s} z orders {zo}: K={B.shape[-1]:3d}  residual {float(r.pow(2).mean().sqrt()) * 1e3:5.2f} mN "
                      f"(readings RMS {float(fs.pow(2).mean().sqrt()) * 1e3:.0f} mN), force-sum error median "
                      f"{float((r.sum(1).norm(dim=-1) / F.norm(dim=-1)).median()):.4f}", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--part", nargs="*", default=["fit", "basis"], choices=("fit", "basis"))
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    torch.set_num_threads(1)
    if "basis" in args.part:
        basis_part()
    if "fit" in args.part:
        fit_part()


if __name__ == "__main__":
    main()
