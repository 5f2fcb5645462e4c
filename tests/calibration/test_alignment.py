import math

import pytest
import torch

from copskin.calibration.alignment import align_mapping
from copskin.tactile import xela
from copskin.tactile.cop import cop_to_taxels
from copskin.tactile.surface import idw_normal


def _pairs(arr, T=300, seed=0):
    g = torch.Generator().manual_seed(seed)
    p = arr.sample_surface(T, g)
    n = idw_normal(p, arr.positions, arr.normals, 1e-7)
    t = torch.randn(T, 3, generator=g, dtype=torch.float64)
    t = t - n * (t * n).sum(-1, keepdim=True)
    F = (0.3 + 1.7 * torch.rand(T, 1, generator=g, dtype=torch.float64)) * (n + 0.3 * t)
    return p, F


def test_recovers_the_spread_of_its_own_model():
    torch.set_num_threads(1)
    arr = xela.patch4x4()
    p, F = _pairs(arr)
    readings = cop_to_taxels(F, p, arr.positions, arr.normals, 0.55 * arr.pitch, arr.pitch)
    res = align_mapping(arr, readings, F, p, steps=150, lr=0.05)
    assert abs(res.sigma / arr.pitch - 0.55) < 0.03, res.sigma / arr.pitch
    assert res.force_rmse_after < 0.5 * res.force_rmse_before


def test_normal_only_and_bad_input():
    arr = xela.patch4x4()
    p, F = _pairs(arr, T=50)
    readings = cop_to_taxels(F, p, arr.positions, arr.normals, 0.75 * arr.pitch, arr.pitch)
    res = align_mapping(arr, readings, F, p, normal_only=True, steps=5)
    assert res.normal_only and math.isfinite(res.force_rmse_after)
    with pytest.raises(ValueError, match="NaN"):
        align_mapping(arr, readings * float("nan"), F, p, steps=1)
    with pytest.raises(ValueError, match="forces_s"):
        align_mapping(arr, readings[:, :5], F, p, steps=1)
