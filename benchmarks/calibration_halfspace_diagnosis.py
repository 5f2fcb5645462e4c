"""Why the mappings fail on the clean half-space tip (issue 16, item 2; docs/calibration.md,
"Why every mapping fails on the half-space"): each torque predictor at the TRUE rotations
against the noise floor, and what the readings' models mispredict (force sum vs the true force:
magnitude and direction; the parallel model's per-taxel direction error) split by the
contact's shear and by where it lands (flat part vs the tip's curved end).

    PYTHONPATH=. python benchmarks/calibration_halfspace_diagnosis.py [--module index_tip] [--corrupted]
    PYTHONPATH=. python benchmarks/calibration_halfspace_diagnosis.py --polar   # the gain/crosstalk floor

``--polar``: the rotation that the corruption of ``halfspace.corrupt`` (gain 10 % per axis,
crosstalk 5 %) hides in each taxel — the polar factor of ``K_i`` and, to first order, the
antisymmetric part of the crosstalk — over 100 000 draws (median / p95 / max, deg).
"""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "calibration"))


def main() -> None:
    from halfspace import halfspace_recording

    from copskin.calibration.joint_stage import direction_predict
    from copskin.calibration.problem import predict_torques, prepare

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--module", default="index_tip")
    ap.add_argument("--frames", type=int, default=2400)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--corrupted", action="store_true")
    ap.add_argument("--polar", action="store_true")
    args = ap.parse_args()
    if args.polar:
        rng = np.random.default_rng(0)
        n = 100000
        K = np.eye(3) * (1 + 0.1 * rng.standard_normal((n, 1, 3))) + 0.05 * rng.standard_normal((n, 3, 3)) * (1 - np.eye(3))
        U, _, Vt = np.linalg.svd(K)
        Rp = U @ Vt
        ang = np.degrees(np.arccos(np.clip((np.trace(Rp, axis1=1, axis2=2) - 1) / 2, -1, 1)))
        A = (K - K.transpose(0, 2, 1)) / 2
        w = np.degrees(np.linalg.norm(np.stack([A[:, 2, 1], A[:, 0, 2], A[:, 1, 0]], 1), axis=1))
        print(f"polar factor of K_i: median {np.median(ang):.2f}, p95 {np.percentile(ang, 95):.2f}, max {ang.max():.2f} deg; "
              f"antisymmetric part of the crosstalk: median {np.median(w):.2f} deg")
        return
    warnings.simplefilter("ignore")
    torch.set_num_threads(1)
    kw = {} if args.corrupted else dict(shear=0.0, gain_err=0.0, crosstalk=0.0, offset=0.0)
    idle = args.frames // 10
    rec, Rt, kin, tr = halfspace_recording(args.module, T=args.frames - idle, idle=idle, seed=args.seed,
                                           truth=True, **kw)
    prob = prepare(rec, kinematics=kin)
    rows = prob.rows
    F, P, fs = tr["force"][rows], tr["point"][rows], tr["taxels_s"][rows]
    floor = prob.counts["idle_tau_rms"]
    tau = prob.tau.numpy()
    R = torch.tensor(Rt)
    arr = prob.array
    one = torch.tensor(1.0, dtype=torch.float64)
    sig = torch.tensor(0.75 * arr.pitch, dtype=torch.float64)
    lam = torch.tensor(0.1, dtype=torch.float64)

    def rms(x):
        return float(np.sqrt(np.mean(x ** 2)))

    def lsq_gain(pred):
        return float((pred * tau).sum() / (pred * pred).sum())

    print(f"{args.module}, {'corrupted' if args.corrupted else 'clean'} half-space, {len(rows)} contact frames, "
          f"noise floor (idle torque RMS) {floor * 1e3:.2f} mN·m")
    # the truth: the true force at the true point (the recording's own torques; only noise and tare left)
    Ct = kin.torque_maps(prob.q, P)
    print(f"  true force at the true point:             {rms(np.einsum('tkj,tj->tk', Ct, F) - tau) / floor:.2f}x floor")
    print("  at the TRUE rotations (torque RMS / floor; the parallel predictor against floor·√(3/4)):")
    pp = direction_predict(prob, R)
    print(f"    parallel (readings' direction, |F| from the torques): {rms(pp - tau) / (floor * np.sqrt(.75)):.2f}x")
    for name, pts in (("paper CoP, rotation-invariant point", prob), ("refined CoP points", None)):
        pr = prob if pts is not None else prob.with_points(prob.refined_points(R, float(sig), float(lam)))
        p = predict_torques(pr, R, sig, lam, one).numpy()
        g = lsq_gain(p)
        print(f"    {name}: {rms(g * p - tau) / floor:.2f}x (gain {g:.3f})")
    p = predict_torques(prob, R, sig, lam, one, "sum").numpy()
    g = lsq_gain(p)
    print(f"    force sum, global gain: {rms(g * p - tau) / floor:.2f}x (gain {g:.3f})")
    # the same at the TRUE points (so only the force estimate is wrong)
    prt = prob.with_points(torch.tensor(P))
    p = predict_torques(prt, R, sig, lam, one, "sum").numpy()
    g = lsq_gain(p)
    print(f"    force sum at the true points: {rms(g * p - tau) / floor:.2f}x (gain {g:.3f})")
    pp = direction_predict(prt, R)
    print(f"    parallel at the true points: {rms(pp - tau) / (floor * np.sqrt(.75)):.2f}x")
    # exact force direction with the torques' magnitude at the true point: the floor of 'direction' models
    v = np.einsum("tkj,tj->tk", Ct, F / np.linalg.norm(F, axis=1, keepdims=True))
    m = (v * tau).sum(1, keepdims=True) / (v * v).sum(1, keepdims=True)
    print(f"    true direction, |F| from torques, true point: {rms(m * v - tau) / (floor * np.sqrt(.75)):.2f}x")

    # the readings: the force sum against the true force
    Fs = fs.sum(1)
    nF = np.linalg.norm(F, axis=1)
    ratio = np.linalg.norm(Fs, axis=1) / nF
    ang = np.degrees(np.arccos(np.clip((Fs * F).sum(1) / (np.linalg.norm(Fs, axis=1) * nF), -1, 1)))
    # region: the contact normal's angle from the module's mean normal
    nrm = arr.normals_np
    nbar = nrm.mean(0) / np.linalg.norm(nrm.mean(0))
    dist = np.linalg.norm(P[:, None] - arr.positions_np[None], axis=-1)
    wn = 1 / np.maximum(dist, 1e-9) ** 4
    nc = wn @ nrm
    nc /= np.linalg.norm(nc, axis=1, keepdims=True)
    tilt = np.degrees(np.arccos(np.clip(nc @ nbar, -1, 1)))
    shear = np.linalg.norm(F - (F * nc).sum(1, keepdims=True) * nc, axis=1) / nF
    curved = tilt > 30
    err_pt = np.linalg.norm(prob.points.numpy() - P, axis=1) * 1e3
    print("  force sum of the true sensor-frame readings vs the true force:")
    for lab, msk in (("all", np.ones(len(rows), bool)), ("flat (contact normal < 30° from the mean)", ~curved),
                     ("curved end (≥ 30°)", curved), ("shear < 0.1", shear < 0.1), ("shear ≥ 0.25", shear >= 0.25)):
        if msk.sum() == 0:
            continue
        print(f"    {lab:45s} n={msk.sum():4d}  |sum|/|F| median {np.median(ratio[msk]):.3f} "
              f"(p5–p95 {np.percentile(ratio[msk], 5):.3f}–{np.percentile(ratio[msk], 95):.3f}), "
              f"direction error median {np.median(ang[msk]):.2f}° p95 {np.percentile(ang[msk], 95):.2f}°, "
              f"point error median {np.median(err_pt[msk]):.2f} mm")
    # per taxel: the angle between a loaded taxel's reading and the load, by distance from the contact
    fn = np.linalg.norm(fs, axis=-1)
    a = np.degrees(np.arccos(np.clip((fs * F[:, None]).sum(-1) / np.maximum(fn * nF[:, None], 1e-300), -1, 1)))
    rel = fn / fn.max(1, keepdims=True)
    dp = dist / arr.pitch
    print("  per taxel (readings ≥ 5 % of the frame's largest): angle between reading and load, by distance:")
    for lo, hi in ((0, 0.5), (0.5, 1.0), (1.0, 1.5), (1.5, 2.5)):
        msk = (rel >= 0.05) & (dp >= lo) & (dp < hi)
        if msk.sum():
            print(f"    {lo:.1f}–{hi:.1f} pitch: n={msk.sum():6d}  median {np.median(a[msk]):5.1f}°  "
                  f"p95 {np.percentile(a[msk], 95):5.1f}°  (weighted share of the reading norm {fn[msk].sum() / fn[rel >= 0.05].sum():.2f})")
    # in the taxel's own frame: the reading's normal part vs a radial in-plane part
    d = arr.positions_np[None] - P[:, None]
    dpar = d - (d * nrm[None]).sum(-1, keepdims=True) * nrm[None]
    er = dpar / np.maximum(np.linalg.norm(dpar, axis=-1, keepdims=True), 1e-12)
    fnor = (fs * nrm[None]).sum(-1)
    frad = (fs * er).sum(-1)
    ftan = np.linalg.norm(fs - fnor[..., None] * nrm[None] - frad[..., None] * er, axis=-1)
    msk = (rel >= 0.05) & (dp >= 0.5) & (~curved[:, None]) & (shear[:, None] < 0.1)
    if msk.sum():
        print(f"    normal presses on the flat part, neighbours 0.5–2.5 pitch: radial/normal part median "
              f"{np.median(frad[msk] / fnor[msk]):.2f}, across (θ) part / normal {np.median(ftan[msk] / np.abs(fnor[msk])):.3f}")


if __name__ == "__main__":
    main()
