"""Synthetic calibration recordings without stepping MuJoCo: for tests and benchmarks.

Contact points are sampled on the module's taxel surface, forces ``F (n + s t)`` with
``F ~ U(0.3, 2)`` N and shear ratio ``s ~ U(0, 0.5)``; the torques are the static balance
``τ = −J(q, p)ᵀ f`` from the hand model's exact Jacobians at the *true* points, plus a
constant gravity-like offset that the tare must remove (idle frames carry it too); readings
come from ``response`` — ``"mapping"`` (``cop_to_taxels`` itself: the consistent case that
checks the fit's own machinery) or an elastic-layer kernel (``"kernel"``, ``"boussinesq"``) —
rotated into hidden true frames (offsets up to ``max_deg``), plus noise.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from copskin.calibration.dataset import CalibrationRecording, finger_of_module
from copskin.calibration.kinematics import ModuleKinematics
from copskin.calibration.response import ElasticLayer, elastic_taxel_forces
from copskin.tactile import xela
from copskin.tactile.cop import cop_to_taxels, sensor_to_taxel
from copskin.tactile.rotations import random_rotation
from copskin.tactile.surface import idw_normal

__all__ = ["synthetic_recording"]


def synthetic_recording(module="index_tip", T=600, idle=60, response="mapping", max_deg=30.0, tau_noise=0.0,
                        taxel_noise=0.0, seed=0, region=None, pose=(0.0, 0.3, 0.3, 0.3), rotations=None):
    """Contacts sampled on the module (no MuJoCo stepping), torques from the hand model's exact
    Jacobians at the true points, readings from ``response`` in hidden true frames (drawn, or
    ``rotations (N, 3, 3)`` given: the same sensor in another recording), at the finger ``pose``."""
    arr = xela.allegro_right()[module]
    g = torch.Generator().manual_seed(seed)
    p = arr.sample_surface(T, g)
    if region is not None:  # all contacts around one taxel
        p = arr.project_to_surface(arr.positions[region] + 0.2 * arr.pitch * torch.randn(T, 3, generator=g, dtype=torch.float64))
    n = idw_normal(p, arr.positions, arr.normals, 1e-7)
    t = torch.randn(T, 3, generator=g, dtype=torch.float64)
    t = t - n * (t * n).sum(-1, keepdim=True)
    t = t / t.norm(dim=-1, keepdim=True) * (0.5 * torch.rand(T, 1, generator=g, dtype=torch.float64))
    F = (0.3 + 1.7 * torch.rand(T, 1, generator=g, dtype=torch.float64)) * (n + t)
    if response == "mapping":
        fs = cop_to_taxels(F, p, arr.positions, arr.normals, 0.75 * arr.pitch, arr.pitch)
    else:
        fs = elastic_taxel_forces(F, p, n, arr, ElasticLayer(kind=response))
    Rt = random_rotation((arr.num_taxels,), math.radians(max_deg), g) @ arr.rotations
    if rotations is not None:
        Rt = torch.as_tensor(np.asarray(rotations), dtype=torch.float64)
    rng = np.random.default_rng(seed)
    ft = sensor_to_taxel(fs, Rt).numpy() + taxel_noise * rng.standard_normal(fs.shape)
    kin = ModuleKinematics(module)
    q = np.tile(np.asarray(pose, dtype=np.float64), (T + idle, 1))
    tau = np.einsum("tkj,tj->tk", kin.torque_maps(q[:T], p.numpy()), F.numpy())
    grav = np.array([0.0, -0.036, -0.015, -0.003])  # a constant "gravity" torque that the tare removes
    tau = np.concatenate([tau, np.zeros((idle, 4))]) + grav + tau_noise * rng.standard_normal((T + idle, 4))
    ft = np.concatenate([ft, (taxel_noise or 0.004) * rng.standard_normal((idle, arr.num_taxels, 3))])
    rec = CalibrationRecording(q=q, tau=tau, taxel_forces=ft, time=np.arange(T + idle) * 0.05, module=module,
                               finger=finger_of_module(module))
    return rec, Rt.numpy(), kin
