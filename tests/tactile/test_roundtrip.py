"""Round trip cop_to_taxels → 5 mN noise → taxels_to_cop on every XELA module type, and the
taxel surface the refined method keeps its point on."""

import numpy as np
import pytest
import torch

from copskin.tactile import xela
from copskin.tactile.roundtrip import round_trip
from copskin.tactile.xela_tip import TIP_SURFACE, surface_residuals

MODULES = {"patch4x4": xela.patch4x4, "palm4x6": xela.palm4x6, "fingertip": xela.fingertip}


@pytest.mark.parametrize("module", list(MODULES))
def test_refined_round_trip_meets_the_targets(module):
    array = MODULES[module]()
    paper = round_trip(array, "paper", num=1000, seed=0).summary()
    refined = round_trip(array, "refined", num=1000, seed=0).summary()
    print(f"\n{module}: paper {paper}\n{module}: refined {refined}")
    assert refined["point_mean_mm"] <= 0.1
    # the target; on the fingertip this is the noise floor (0.994 % measured)
    assert refined["force_mean_pct"] <= 1.0
    # the paper's estimator carries the bias the refined one removes
    assert paper["point_mean_mm"] > 5 * refined["point_mean_mm"]
    assert paper["force_mean_pct"] > 3 * refined["force_mean_pct"]


def test_refined_error_is_the_noise_floor():
    """Noise-free contacts come back exactly (up to λ), and the error scales with the noise."""
    tip = xela.fingertip()
    clean = round_trip(tip, "refined", num=300, seed=3, noise=0.0).summary()
    assert clean["point_mean_mm"] < 1e-3 and clean["force_mean_pct"] < 0.05
    half = round_trip(tip, "refined", num=300, seed=3, noise=0.0025).summary()
    full = round_trip(tip, "refined", num=300, seed=3, noise=0.005).summary()
    assert 1.6 < full["force_mean_pct"] / half["force_mean_pct"] < 2.4
    assert 1.6 < full["point_mean_mm"] / half["point_mean_mm"] < 2.4


def test_taxel_surface_matches_an_independent_fit_of_the_fingertip():
    tip = xela.fingertip()
    pos = tip.positions_np
    mids = np.array([0.5 * (pos[i] + pos[j]) for i, nb in enumerate(tip.neighbors) for j in nb if j > i])
    q = tip.project_to_surface(torch.tensor(mids)).numpy()
    r = np.abs(surface_residuals(np.array(TIP_SURFACE), q))
    # the analytic pad fit itself misses the taxels by up to 0.24 mm
    assert np.median(r) < 0.1e-3 and r.max() < 0.3e-3
    # the surface interpolates the taxels
    taxels_on = tip.project_to_surface(tip.positions)
    assert float((taxels_on - tip.positions).norm(dim=-1).max()) < 1e-9
    # converged: more iterations do not move the points
    q10 = tip.project_to_surface(torch.tensor(mids), iterations=10).numpy()
    assert np.abs(q10 - q).max() < 5e-6


def test_flat_surface_is_exact():
    patch = xela.patch4x4()
    assert float(patch.shape_operators.abs().max()) == 0.0
    p = torch.tensor([[0.01, 0.012, 0.009], [0.003, 0.02, -0.01]], dtype=torch.float64)
    q = patch.project_to_surface(p)
    torch.testing.assert_close(q[:, 2], torch.full((2,), 4e-3, dtype=torch.float64), atol=1e-15, rtol=0)
    torch.testing.assert_close(q[:, :2], p[:, :2], atol=1e-15, rtol=0)


@pytest.mark.parametrize("module", list(MODULES))
def test_batched_paper_method_matches_the_per_frame_numpy_transcription(module):
    from copskin.tactile.cop import CoPModel
    from copskin.tactile.reference import paper_cop_to_taxels, paper_taxels_to_cop
    from copskin.tactile.roundtrip import random_contacts

    array = MODULES[module]()
    model = CoPModel(array)
    g = torch.Generator().manual_seed(7)
    force, point = random_contacts(array, 20, g)
    with torch.no_grad():
        taxels = model.cop_to_taxels(force, point)
        taxels = taxels + 0.01 * torch.randn(taxels.shape, generator=g, dtype=taxels.dtype)
        res = model.taxels_to_cop(taxels)
    pos, nrm = array.positions_np, array.normals_np
    sigma, lam = float(model.sigma), float(model.lam)
    for k in range(20):
        ref_t = paper_cop_to_taxels(force[k].numpy(), point[k].numpy(), pos, nrm, sigma, array.pitch)
        np.testing.assert_allclose(model.cop_to_taxels(force[k], point[k]).detach().numpy(), ref_t,
                                   atol=1e-12)
        f, p, n, active = paper_taxels_to_cop(taxels[k].numpy(), pos, nrm, sigma, model.eps, lam, array.pitch)
        assert active == bool(res.active[k])
        np.testing.assert_allclose(res.force[k].numpy(), f, atol=1e-10)
        np.testing.assert_allclose(res.point[k].numpy(), p, atol=1e-12)
        np.testing.assert_allclose(res.normal[k].numpy(), n, atol=1e-10)
