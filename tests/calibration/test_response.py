import numpy as np
import torch

from copskin.calibration.response import ElasticLayer, elastic_taxel_forces
from copskin.tactile.geometry import SensorArray


def _grid(n=25, pitch=1e-3):
    k = np.arange(n) - (n - 1) / 2
    xx, yy = np.meshgrid(k * pitch, k * pitch, indexing="ij")
    pos = np.stack([xx.ravel(), yy.ravel(), np.zeros(n * n)], 1)
    return SensorArray.create("grid", pos, np.tile([0, 0, -1.0], (n * n, 1)), np.tile(np.eye(3), (n * n, 1, 1)),
                              pitch=pitch)


def test_full_load_is_transmitted_and_kernel_keeps_direction():
    arr = _grid()
    F = torch.tensor([[0.3, -0.2, -1.0]], dtype=torch.float64)  # pressing in (−z is inward here)
    p = torch.zeros(1, 3, dtype=torch.float64)
    n = torch.tensor([[0, 0, -1.0]], dtype=torch.float64)
    for kind in ("kernel", "boussinesq"):
        f = elastic_taxel_forces(F, p, n, arr, ElasticLayer(kind=kind, press_calibrated=False, depth_per_pitch=1.5))
        total = f.sum(1)[0]
        # the grid covers ±12 mm around a 1.5 mm-deep load: the normal-stress tail beyond holds
        # < 1 %; the Cerruti shear traction decays as 1/r³ only, so its tail is larger
        assert abs(float(total[2] - F[0, 2])) < 0.012, (kind, total)
        lo = 0.99 if kind == "kernel" else 0.75
        ratio = total[:2] / F[0, :2]
        assert torch.all((ratio > lo) & (ratio < 1.001)), (kind, total)
    f = elastic_taxel_forces(F, p, n, arr, ElasticLayer(press_calibrated=False))[0]
    big = f.norm(dim=-1) > 1e-4
    cos = (f[big] @ F[0]) / (f[big].norm(dim=-1) * F[0].norm())
    assert torch.all(cos > 1 - 1e-12)


def test_boussinesq_shear_loads_front_in_compression():
    arr = _grid(9, 2e-3)
    F = torch.tensor([[1.0, 0.0, 0.0]], dtype=torch.float64)  # pure shear along +x
    f = elastic_taxel_forces(F, torch.zeros(1, 3, dtype=torch.float64), torch.tensor([[0, 0, -1.0]], dtype=torch.float64),
                             arr, ElasticLayer(kind="boussinesq", press_calibrated=False))[0]
    x = arr.positions[:, 0]
    normal = -f[:, 2]  # inward component
    assert normal[x > 1e-3].sum() > 0.05 and normal[x < -1e-3].sum() < -0.05
    assert abs(float(normal.sum())) < 1e-3


def test_press_calibrated_scale():
    from copskin.tactile import xela

    arr = xela.patch4x4()
    f = elastic_taxel_forces(arr.normals, arr.positions, arr.normals, arr, ElasticLayer())
    self_resp = f[torch.arange(16), torch.arange(16)].norm(dim=-1)
    assert abs(float(self_resp.mean()) - 1.0) < 1e-9
