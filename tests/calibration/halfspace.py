"""An independent skin for the calibration tests: an elastic half-space (Boussinesq + Cerruti,
full stress tensor, Poisson ratio ν) whose traction is integrated over each taxel's cell, then
corrupted as a real skin would be (per-taxel gain and crosstalk matrices, reading offsets).

Written apart from the project's response models (``copskin/calibration/response.py``, the CoP
mapping) and never used to tune an estimator: numpy only, its own quadrature, its own press
calibration. From the project it takes only the geometry (taxel positions, normals, pitch,
surface sampling) and the hand's kinematics (``ModuleKinematics.torque_maps``), which a real
hand shares with the model.

Physics, per contact (point load ``F`` at surface point ``c``, half-space with inward normal
``n_c``; local frame ``z`` along ``n_c`` into the body, ``x`` along the tangential load):

* Boussinesq (normal load ``P = F·n_c``; tension positive, Johnson, *Contact Mechanics* §3.2):
  ``σ_zz = −3P z³/(2πρ⁵)``, ``σ_rz = −3P r z²/(2πρ⁵)``,
  ``σ_rr = P/(2π) [(1−2ν)/r² (1 − z/ρ) − 3 z r²/ρ⁵]``,
  ``σ_θθ = −P(1−2ν)/(2π) [1/r² (1 − z/ρ) − z/ρ³]``;
* Cerruti (tangential load ``Q`` along ``x``; §3.3):
  ``σ_xx = −Q x/(2πρ³) [3x²/ρ² − (1−2ν)/(ρ+z)² (ρ² − y² − 2ρy²/(ρ+z))]``,
  ``σ_yy = −Q x/(2πρ³) [3y²/ρ² − (1−2ν)/(ρ+z)² (3ρ² − x² − 2ρx²/(ρ+z))]``,
  ``σ_zz = −3Q x z²/(2πρ⁵)``, ``σ_xz = −3Q x² z/(2πρ⁵)``, ``σ_yz = −3Q x y z/(2πρ⁵)``,
  ``σ_xy = −Q y/(2πρ³) [3x²/ρ² − (1−2ν)/(ρ+z)² (ρ² − x² − 2ρx²/(ρ+z))]``;
* taxel ``i`` measures the force transmitted through its cell, a square of side ``pitch`` a
  depth ``h`` under its surface point, in the plane ⟂ ``n_i``: ``f_i = ∫ −σ n_i dA`` (3×3
  Gauss–Legendre points per side), so a compressive press gives ``f·n > 0``; over a whole plane
  ``∫ −σ n dA = F`` (checked by a test of this helper);
* press calibration: readings divided by one number per array, the mean response of a taxel to
  a 1 N normal press on it;
* corruption per taxel: ``f_T,i = K_i R_iᵀ f_S,i + o_i + noise`` with ``K_i = diag(1 + γ_i) + X_i``
  (``γ ~ N(0, gain_err²)`` per axis, off-diagonal crosstalk ``X ~ N(0, crosstalk²)``), offsets
  ``o_i ~ N(0, offset²)`` per axis (present in idle frames too, as after a drifting tare).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["halfspace_stress", "cell_forces", "halfspace_recording", "random_rotations", "corrupt"]

_GL = np.polynomial.legendre.leggauss(3)


def halfspace_stress(F, c, nc, x, nu=0.45):
    """Stress tensors ``(M, 3, 3)`` (Pa, tension positive) at points ``x (M, 3)`` of a half-space
    with inward normal ``nc (3,)`` loaded by a point force ``F (3,)`` (N, acting into the body
    along ``+nc`` for a press) at ``c (3,)``. Points above the surface are clipped to 1 µm below."""
    F, c, nc = (np.asarray(v, dtype=np.float64) for v in (F, c, nc))
    nc = nc / np.linalg.norm(nc)
    P = float(F @ nc)
    Qv = F - P * nc
    Q = float(np.linalg.norm(Qv))
    ex = Qv / Q if Q > 1e-12 else _any_perp(nc)
    ey = np.cross(nc, ex)
    L = np.stack([ex, ey, nc])  # rows: local axes
    d = (np.asarray(x, dtype=np.float64) - c) @ L.T
    X, Y, Z = d[:, 0], d[:, 1], np.maximum(d[:, 2], 1e-6)
    r2 = X * X + Y * Y
    rho = np.sqrt(r2 + Z * Z)
    s = np.zeros((len(d), 3, 3))
    # Boussinesq in cylindrical components, then to Cartesian
    r = np.sqrt(r2)
    with np.errstate(invalid="ignore", divide="ignore"):
        cr, sr = np.where(r > 0, X / r, 1.0), np.where(r > 0, Y / r, 0.0)
        a = np.where(r > 1e-12, (1 - Z / rho) / np.maximum(r2, 1e-300), 0.5 / (Z * Z))
    srr = P / (2 * math.pi) * ((1 - 2 * nu) * a - 3 * Z * r2 / rho ** 5)
    stt = -P * (1 - 2 * nu) / (2 * math.pi) * (a - Z / rho ** 3)
    szz = -3 * P * Z ** 3 / (2 * math.pi * rho ** 5)
    srz = -3 * P * r * Z ** 2 / (2 * math.pi * rho ** 5)
    s[:, 0, 0] = srr * cr ** 2 + stt * sr ** 2
    s[:, 1, 1] = srr * sr ** 2 + stt * cr ** 2
    s[:, 0, 1] = s[:, 1, 0] = (srr - stt) * sr * cr
    s[:, 2, 2] = szz
    s[:, 0, 2] = s[:, 2, 0] = srz * cr
    s[:, 1, 2] = s[:, 2, 1] = srz * sr
    if Q > 1e-12:  # Cerruti
        k = (1 - 2 * nu) / (rho + Z) ** 2
        b = Q / (2 * math.pi * rho ** 3)
        s[:, 0, 0] += -b * X * (3 * X * X / rho ** 2 - k * (rho ** 2 - Y * Y - 2 * rho * Y * Y / (rho + Z)))
        s[:, 1, 1] += -b * X * (3 * Y * Y / rho ** 2 - k * (3 * rho ** 2 - X * X - 2 * rho * X * X / (rho + Z)))
        sxy = -b * Y * (3 * X * X / rho ** 2 - k * (rho ** 2 - X * X - 2 * rho * X * X / (rho + Z)))
        s[:, 0, 1] += sxy
        s[:, 1, 0] += sxy
        c5 = 3 * Q / (2 * math.pi * rho ** 5)
        s[:, 2, 2] += -c5 * X * Z * Z
        s[:, 0, 2] += -c5 * X * X * Z
        s[:, 2, 0] += -c5 * X * X * Z
        s[:, 1, 2] += -c5 * X * Y * Z
        s[:, 2, 1] += -c5 * X * Y * Z
    return np.einsum("ai,mab,bj->mij", L, s, L)  # back to the sensor frame


def _any_perp(n):
    a = np.array([1.0, 0, 0]) if abs(n[0]) < 0.9 else np.array([0, 1.0, 0])
    v = a - (a @ n) * n
    return v / np.linalg.norm(v)


def _cells(pos, nrm, pitch, depth):
    """Gauss points ``(N, 9, 3)``, weights ``(9,)`` (m²) of the taxels' cells."""
    u, w = _GL
    u, w = 0.5 * pitch * u, 0.5 * pitch * w
    pts, wts = [], np.outer(w, w).reshape(-1)
    for p, n in zip(pos, nrm):
        t1 = _any_perp(n)
        t2 = np.cross(n, t1)
        g = p + depth * n + u[:, None, None] * t1 + u[None, :, None] * t2
        pts.append(g.reshape(-1, 3))
    return np.stack(pts), wts


def cell_forces(F, c, nc, pos, nrm, pitch, depth, nu=0.45):
    """Taxel forces ``(N, 3)`` in the sensor frame: ``f_i = ∫_cell −σ n_i dA`` (module doc)."""
    pts, wts = _cells(pos, nrm, pitch, depth)
    N = len(pos)
    sig = halfspace_stress(F, c, nc, pts.reshape(-1, 3), nu).reshape(N, -1, 3, 3)
    return -np.einsum("nkij,nj,k->ni", sig, nrm, wts)


def random_rotations(n, max_deg, rng):
    """``(n, 3, 3)`` rotations about uniform axes by angles uniform in ``[0, max_deg]``."""
    ax = rng.standard_normal((n, 3))
    ax /= np.linalg.norm(ax, axis=1, keepdims=True)
    th = np.radians(max_deg) * rng.random(n)
    K = np.zeros((n, 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -ax[:, 2], ax[:, 1], -ax[:, 0]
    K[:, 1, 0], K[:, 2, 0], K[:, 2, 1] = ax[:, 2], -ax[:, 1], ax[:, 0]
    s, c = np.sin(th)[:, None, None], np.cos(th)[:, None, None]
    return np.eye(3) + s * K + (1 - c) * K @ K


def halfspace_recording(module="index_tip", T=600, idle=60, seed=0, max_deg=30.0, poses=((0.0, 0.3, 0.3, 0.3),),
                        gain_err=0.10, crosstalk=0.05, offset=0.005, tau_noise=0.002, taxel_noise=0.005,
                        depth_per_pitch=1.0, nu=0.45, shear=0.5, weak=0, dead_tau=None, dead_taxel=None, truth=False):
    """A calibration recording from this skin: ``T`` contact frames (``F ~ U(0.3, 2)`` N along
    the inward normal plus shear up to ``shear`` of it, at uniform surface points) and ``idle``
    rest frames, split over ``poses``; torques ``τ = g(q) − Jᵀ… `` (the hand's exact torque maps,
    a pose-dependent gravity torque) plus ``tau_noise``; ``weak`` extra frames whose contact
    (0.05–0.5 N) lands on an insensitive spot (readings × 0.05: they read as idle, their torques
    do not); ``dead_tau``/``dead_taxel``: a joint / a taxel whose channel reads 0 throughout.
    Returns ``(recording, true rotations (N, 3, 3), kinematics)``; rows are shuffled. ``truth``:
    also a dict of the recording rows' true contact ``force``/``point`` ``(T, 3)`` (NaN at idle
    rows) and the noise-free sensor-frame taxel forces ``taxels_s``."""
    from copskin.calibration.dataset import CalibrationRecording, finger_of_module
    from copskin.calibration.kinematics import ModuleKinematics
    from copskin.tactile import xela

    import torch

    arr = xela.allegro_right()[module]
    pos, nrm, pitch = arr.positions_np, arr.normals_np, float(arr.pitch)
    depth = depth_per_pitch * pitch
    rng = np.random.default_rng(seed)
    g = torch.Generator().manual_seed(seed)
    N = arr.num_taxels
    Rt = random_rotations(N, max_deg, rng) @ arr.rotations_np
    K = np.eye(3) * (1 + gain_err * rng.standard_normal((N, 1, 3))) + crosstalk * rng.standard_normal((N, 3, 3)) * (1 - np.eye(3))
    o = offset * rng.standard_normal((N, 3))
    # press calibration: the mean response of a taxel to a 1 N normal press on its own point
    scale = np.mean([cell_forces(nrm[i], pos[i], nrm[i], pos, nrm, pitch, depth, nu)[i] @ nrm[i] for i in range(N)])
    kin = ModuleKinematics(module)
    n_all = T + weak
    pts = arr.sample_surface(n_all, g).numpy()
    # inward normal at a point: the nearest taxels' normals, inverse-distance weighted
    dist = np.linalg.norm(pts[:, None] - pos[None], axis=-1)
    wn = 1.0 / np.maximum(dist, 1e-9) ** 4
    nc = wn @ nrm
    nc /= np.linalg.norm(nc, axis=1, keepdims=True)
    tang = rng.standard_normal((n_all, 3))
    tang -= (tang * nc).sum(1, keepdims=True) * nc
    tang /= np.linalg.norm(tang, axis=1, keepdims=True)
    mag = np.where(np.arange(n_all) < T, rng.uniform(0.3, 2.0, n_all), rng.uniform(0.05, 0.5, n_all))
    F = mag[:, None] * (nc + shear * rng.random((n_all, 1)) * tang)
    fs = np.stack([cell_forces(F[t], pts[t], nc[t], pos, nrm, pitch, depth, nu) for t in range(n_all)]) / scale
    fs[T:] *= 0.05
    P = len(poses)
    q_c = np.asarray(poses, dtype=np.float64)[np.arange(n_all) % P]
    q_i = np.asarray(poses, dtype=np.float64)[np.arange(idle) % P]
    q = np.concatenate([q_c, q_i]) + 2e-4 * rng.standard_normal((n_all + idle, 4))
    grav = lambda qq: np.stack([0 * qq[:, 0], -0.036 * np.cos(qq[:, 1]), -0.015 * np.cos(qq[:, 1] + qq[:, 2]),  # noqa: E731
                                -0.003 * np.cos(qq[:, 1] + qq[:, 2] + qq[:, 3])], 1)
    tau = np.concatenate([np.einsum("tkj,tj->tk", kin.torque_maps(q[:n_all], pts), F), np.zeros((idle, 4))])
    tau = tau + grav(q) + tau_noise * rng.standard_normal(tau.shape)
    f_all = np.concatenate([fs, np.zeros((idle, N, 3))])
    ft = np.einsum("nab,ncb,tnc->tna", K, Rt, f_all) + o + taxel_noise * rng.standard_normal(f_all.shape)
    if dead_tau is not None:
        tau[:, dead_tau] = 0.0
    if dead_taxel is not None:
        ft[:, dead_taxel] = 0.0
    perm = rng.permutation(len(q))
    rec = CalibrationRecording(q=q[perm], tau=tau[perm], taxel_forces=ft[perm], time=np.arange(len(q)) * 0.05,
                               module=module, finger=finger_of_module(module))
    if not truth:
        return rec, Rt, kin
    Fa = np.concatenate([F, np.full((idle, 3), np.nan)])[perm]
    Pa = np.concatenate([pts, np.full((idle, 3), np.nan)])[perm]
    return rec, Rt, kin, {"force": Fa, "point": Pa, "taxels_s": f_all[perm]}


def corrupt(rec, gain_err=0.10, crosstalk=0.05, offset=0.005, seed=0):
    """``rec`` with its raw readings corrupted per taxel as in :func:`halfspace_recording`:
    ``f ← K_i f + o_i``, ``K_i = diag(1 + γ_i) + X_i`` (per axis ``γ ~ N(0, gain_err²)``,
    off-diagonal ``X ~ N(0, crosstalk²)``), ``o_i ~ N(0, offset²)`` (N), in every frame."""
    rng = np.random.default_rng(1000 + seed)
    N = rec.taxel_forces.shape[1]
    K = np.eye(3) * (1 + gain_err * rng.standard_normal((N, 1, 3))) + crosstalk * rng.standard_normal((N, 3, 3)) * (1 - np.eye(3))
    o = offset * rng.standard_normal((N, 3))
    f = np.einsum("nab,tnb->tna", K, rec.taxel_forces) + o
    return rec.__class__(**{**rec.__dict__, "taxel_forces": f})
