"""The CoP model: analytic cases, invariants, gradients and input checks."""

import math

import pytest
import torch

from copskin.tactile.cop import CoPModel, sensor_to_taxel, taxel_to_sensor
from copskin.tactile.rotations import random_rotation

METHODS = ["paper", "refined"]


def _inward(array, k, magnitude):
    return array.normals[k] * magnitude


def test_one_pressed_taxel_paper_is_exact(grid):
    m = CoPModel(grid, lam=0.01)
    k = 5
    forces = torch.zeros(16, 3, dtype=torch.float64)
    forces[k] = _inward(grid, k, 1.3)
    res = m.taxels_to_cop(forces)
    assert bool(res.active)
    torch.testing.assert_close(res.point, grid.positions[k], atol=1e-12, rtol=0)
    torch.testing.assert_close(res.normal, grid.normals[k], atol=1e-9, rtol=0)
    # M_k = I at the taxel itself, so f = f_k / (1 + λ²)
    torch.testing.assert_close(res.force, forces[k] / (1 + 0.01 ** 2), atol=1e-12, rtol=0)


def test_one_pressed_taxel_on_curved_array_takes_its_normal(curved):
    m = CoPModel(curved)
    k = 12
    forces = torch.zeros(curved.num_taxels, 3, dtype=torch.float64)
    forces[k] = _inward(curved, k, 0.8)
    res = m.taxels_to_cop(forces)
    torch.testing.assert_close(res.point, curved.positions[k], atol=1e-12, rtol=0)
    # the coincident taxel dominates the inverse-distance weights (δ = 1e-4 pitch)
    assert float((res.normal * curved.normals[k]).sum()) > 1 - 1e-6
    assert float((res.force - forces[k]).norm().detach() / 0.8) < 1e-3


@pytest.mark.parametrize("method", METHODS)
def test_symmetric_press_lands_on_the_symmetry_point(grid, method):
    m = CoPModel(grid, method=method)
    centre = grid.positions.mean(0)
    f = torch.tensor([0.0, 0.0, -1.0], dtype=torch.float64)
    taxels = m.cop_to_taxels(f, centre)
    # the four central taxels carry the same load
    central = [5, 6, 9, 10]
    norms = taxels[central].norm(dim=-1)
    torch.testing.assert_close(norms, norms[:1].expand(4), atol=1e-12, rtol=0)
    res = m.taxels_to_cop(taxels)
    torch.testing.assert_close(res.point, centre, atol=1e-9, rtol=0)
    torch.testing.assert_close(res.force, f, atol=2e-4, rtol=0)  # λ shrinkage only


@pytest.mark.parametrize("method", METHODS)
def test_pure_shear(grid, method):
    m = CoPModel(grid, method=method)
    centre = grid.positions.mean(0)
    f = torch.tensor([0.3, -0.2, 0.0], dtype=torch.float64)
    taxels = m.cop_to_taxels(f, centre)
    # with n·f = 0 the model reduces to f_i = w_i f: every taxel force is parallel to f
    w = torch.exp(-((grid.positions - centre) ** 2).sum(-1) / (2 * float(m.sigma.detach()) ** 2))
    torch.testing.assert_close(taxels, w[:, None] * f, atol=1e-12, rtol=0)
    res = m.taxels_to_cop(taxels)
    torch.testing.assert_close(res.point, centre, atol=1e-9, rtol=0)
    torch.testing.assert_close(res.force, f, atol=1e-4, rtol=0)
    assert abs(float(res.force[2].detach())) < 1e-9


def test_cop_to_taxels_is_linear_in_the_force(curved, gen):
    m = CoPModel(curved)
    p = curved.sample_surface(8, generator=gen)
    f1 = torch.randn(8, 3, generator=gen, dtype=torch.float64)
    f2 = torch.randn(8, 3, generator=gen, dtype=torch.float64)
    lhs = m.cop_to_taxels(2.0 * f1 - 0.5 * f2, p)
    rhs = 2.0 * m.cop_to_taxels(f1, p) - 0.5 * m.cop_to_taxels(f2, p)
    torch.testing.assert_close(lhs, rhs, atol=1e-12, rtol=0)


@pytest.mark.parametrize("method", METHODS)
def test_force_is_linear_in_the_load(curved, gen, method):
    # ε = 0 keeps the active set fixed under scaling; the estimate is then exactly linear
    m = CoPModel(curved, method=method, eps=0.0)
    p = curved.sample_surface(16, generator=gen)
    f = torch.tensor([0.1, 0.0, -0.5], dtype=torch.float64)
    taxels = m.cop_to_taxels(f.expand(16, 3), p)
    r1 = m.taxels_to_cop(taxels)
    r3 = m.taxels_to_cop(3.0 * taxels)
    torch.testing.assert_close(r3.force, 3.0 * r1.force, atol=1e-9, rtol=1e-7)
    torch.testing.assert_close(r3.point, r1.point, atol=1e-10, rtol=0)


@pytest.mark.parametrize("method", METHODS)
def test_rotation_equivariance(curved, gen, method):
    R = random_rotation((), math.pi, generator=gen)
    t = torch.tensor([0.01, -0.02, 0.03], dtype=torch.float64)
    rotated = curved.transformed(R, t)
    m, mr = CoPModel(curved, method=method), CoPModel(rotated, method=method)
    p = curved.sample_surface(12, generator=gen)
    f = -0.7 * curved.project_to_surface(p) / curved.project_to_surface(p).norm(dim=-1, keepdim=True)
    f = f + 0.1 * torch.randn(12, 3, generator=gen, dtype=torch.float64)
    taxels = m.cop_to_taxels(f, p) + 0.01 * torch.randn(12, curved.num_taxels, 3, generator=gen,
                                                         dtype=torch.float64)
    # the inverse map is equivariant too
    torch.testing.assert_close(mr.cop_to_taxels(f @ R.T, p @ R.T + t), m.cop_to_taxels(f, p) @ R.T,
                               atol=1e-12, rtol=0)
    a = m.taxels_to_cop(taxels)
    b = mr.taxels_to_cop(taxels @ R.T)
    # the refined Jacobian is a central difference along a frame-dependent tangent basis: O(h²)
    tol = 1e-8 if method == "paper" else 1e-7
    torch.testing.assert_close(b.force, a.force @ R.T, atol=tol, rtol=0)
    torch.testing.assert_close(b.point, a.point @ R.T + t, atol=tol / 10, rtol=0)
    torch.testing.assert_close(b.normal, a.normal @ R.T, atol=tol, rtol=0)


@pytest.mark.parametrize("method", METHODS)
def test_no_contact_gives_zeros_and_finite_gradients(grid, gen, method):
    m = CoPModel(grid, method=method)
    forces = 0.005 * torch.randn(4, 16, 3, generator=gen, dtype=torch.float64)  # idle noise < ε
    forces[1] = 0.0
    forces.requires_grad_(True)
    res = m.taxels_to_cop(forces)
    assert not bool(res.active.any())
    for field in (res.force, res.point, res.normal):
        assert float(field.detach().abs().max()) == 0.0
    (res.force.sum() + res.point.sum()).backward()
    assert bool(torch.isfinite(forces.grad).all())
    # inactive frames do not depend on σ: its gradient is absent or exactly zero
    g = m.log_sigma.grad
    assert g is None or (bool(torch.isfinite(g).all()) and float(g.abs().max()) == 0.0)
    assert float(forces.grad.abs().max()) == 0.0


@pytest.mark.parametrize("method", METHODS)
def test_gradcheck_taxels_to_cop(curved, gen, method):
    m = CoPModel(curved, method=method, iterations=3)
    p = curved.sample_surface(2, generator=gen)
    f = torch.tensor([[0.1, 0.05, -0.6], [-0.1, 0.2, -1.0]], dtype=torch.float64)
    taxels = m.cop_to_taxels(f, p).detach()
    taxels = taxels + 0.003 * torch.randn(taxels.shape, generator=gen, dtype=torch.float64)
    taxels[taxels.norm(dim=-1) < 2 * m.eps] *= 0.1  # keep the active set clear of ε
    taxels.requires_grad_(True)

    log_sigma = m.log_sigma.detach().clone().requires_grad_(True)
    lam = m.lam.detach().clone().requires_grad_(True)

    def fn_params(x, ls, la):
        from copskin.tactile.cop import taxels_to_cop
        pos, nrm = curved.geometry(torch.float64)
        r = taxels_to_cop(x, pos, nrm, ls.exp(), m.eps, la, curved.pitch, method, False, None, 3)
        return r.force, r.point, r.normal

    assert torch.autograd.gradcheck(fn_params, (taxels, log_sigma, lam), atol=1e-6, rtol=1e-4)


def test_gradcheck_cop_to_taxels(curved, gen):
    from copskin.tactile.cop import cop_to_taxels

    pos, nrm = curved.geometry(torch.float64)
    p = curved.sample_surface(3, generator=gen).requires_grad_(True)
    f = torch.randn(3, 3, generator=gen, dtype=torch.float64, requires_grad=True)
    ls = torch.tensor(math.log(4e-3), dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda f_, p_, s_: cop_to_taxels(f_, p_, pos, nrm, s_.exp(), curved.pitch),
                                    (f, p, ls))
    # exactly at a taxel the guarded distance keeps the gradient finite
    p_at = curved.positions[3:4].clone().requires_grad_(True)
    out = cop_to_taxels(f[:1], p_at, pos, nrm, ls.exp(), curved.pitch)
    out.sum().backward()
    assert bool(torch.isfinite(p_at.grad).all())


@pytest.mark.parametrize("method", METHODS)
def test_batch_shapes_and_float32(curved, gen, method):
    m = CoPModel(curved, method=method)
    p = curved.sample_surface(6, generator=gen)
    f = torch.tensor([0.1, 0.0, -1.0], dtype=torch.float64).expand(6, 3)
    taxels = m.cop_to_taxels(f, p).reshape(2, 3, curved.num_taxels, 3)
    r = m.taxels_to_cop(taxels)
    assert r.force.shape == (2, 3, 3) and r.active.shape == (2, 3)
    flat = m.taxels_to_cop(taxels.reshape(6, curved.num_taxels, 3))
    torch.testing.assert_close(r.point.reshape(6, 3), flat.point, atol=1e-12, rtol=0)
    r32 = m.taxels_to_cop(taxels.float())
    assert r32.force.dtype == torch.float32
    single = m.taxels_to_cop(taxels[0, 0].float())  # no batch dimension at all
    assert single.point.dtype == torch.float32 and single.point.shape == (3,)
    assert float((r32.point.double() - r.point).abs().max()) < 2e-6  # metres
    assert float((r32.force.double() - r.force).abs().max()) < 1e-4  # newtons


def test_normal_only_keeps_the_normal_component(curved, gen):
    full = CoPModel(curved)
    normal = CoPModel(curved, normal_only=True)
    p = curved.sample_surface(5, generator=gen)
    f = torch.tensor([0.3, 0.2, -1.0], dtype=torch.float64).expand(5, 3)
    taxels = full.cop_to_taxels(f, p)
    a, b = full.taxels_to_cop(taxels), normal.taxels_to_cop(taxels)
    fn = (a.force * a.normal).sum(-1, keepdim=True) * a.normal
    torch.testing.assert_close(b.force, fn, atol=1e-12, rtol=0)
    assert float(torch.linalg.cross(b.force, b.normal).norm(dim=-1).max()) < 1e-12


def test_frame_helpers_round_trip(curved, gen):
    f = torch.randn(4, curved.num_taxels, 3, generator=gen, dtype=torch.float64)
    back = taxel_to_sensor(sensor_to_taxel(f, curved.rotations), curved.rotations)
    torch.testing.assert_close(back, f, atol=1e-12, rtol=0)
    # a pure inward press reads as negative taxel z (the taxel z axis is the outward normal)
    press = sensor_to_taxel(curved.normals[None], curved.rotations)
    torch.testing.assert_close(press[0, :, 2], -torch.ones(curved.num_taxels, dtype=torch.float64))


@pytest.mark.parametrize("kwargs, word", [
    ({"sigma": 0.0}, "sigma"), ({"sigma": -1e-3}, "sigma"), ({"sigma": float("nan")}, "sigma"),
    ({"eps": -1.0}, "eps"), ({"lam": -0.1}, "lam"), ({"method": "magic"}, "method"),
])
def test_bad_parameters_raise(grid, kwargs, word):
    with pytest.raises(ValueError, match=word):
        CoPModel(grid, **kwargs)


def test_bad_inputs_raise(grid, curved):
    m = CoPModel(grid)
    with pytest.raises(ValueError, match="forces"):
        m.taxels_to_cop(torch.zeros(16, 2))
    with pytest.raises(ValueError, match="forces"):  # array of another size
        m.taxels_to_cop(torch.zeros(curved.num_taxels, 3))
    bad = torch.zeros(16, 3)
    bad[3, 1] = float("nan")
    with pytest.raises(ValueError, match="NaN"):
        m.taxels_to_cop(bad)
    bad[3, 1] = float("inf")
    with pytest.raises(ValueError, match="forces"):
        m.taxels_to_cop(bad)
    with pytest.raises(ValueError, match="point"):
        m.cop_to_taxels(torch.zeros(2, 3), torch.zeros(3, 3))
    with pytest.raises(ValueError, match="force"):
        m.cop_to_taxels(torch.zeros(2, 4), torch.zeros(2, 3))
    with pytest.raises(ValueError, match="array"):
        CoPModel("grid")
    with pytest.raises(ValueError, match="valid"):
        m.taxels_to_cop(torch.zeros(16, 3), valid=torch.ones(16))


def test_fast_paper_system_matches_the_direct_formulas(curved, gen):
    from copskin.tactile.spread import normal_equations, paper_system, spread_model

    pos, nrm = curved.geometry(torch.float64)
    p = curved.sample_surface(7, generator=gen) + 1e-4 * torch.randn(7, 3, generator=gen, dtype=torch.float64)
    p[0] = pos[4]  # exactly at a taxel
    forces = torch.randn(7, curved.num_taxels, 3, generator=gen, dtype=torch.float64)
    mask = (torch.rand(7, curved.num_taxels, generator=gen) > 0.3).double()
    sigma = torch.full((7,), 3.5e-3, dtype=torch.float64)
    lam = torch.full((7,), 0.01, dtype=torch.float64)
    w, b, n = spread_model(p, pos, nrm, sigma, 5e-7)
    ata, atb = normal_equations(w, b, n, mask, forces, lam)
    n2, (ata2, atb2) = paper_system(p, pos, nrm, forces, mask, sigma, 5e-7, lam)
    torch.testing.assert_close(n2, n, atol=1e-12, rtol=0)
    torch.testing.assert_close(ata2, ata, atol=1e-10, rtol=0)
    torch.testing.assert_close(atb2, atb, atol=1e-10, rtol=0)


def test_chunked_large_batches_match_one_call(grid, gen):
    from copskin.tactile import cop as cop_module

    m = CoPModel(grid)
    p = grid.sample_surface(64, generator=gen)
    f = torch.tensor([0.2, -0.1, -1.0], dtype=torch.float64).expand(64, 3)
    taxels = (m.cop_to_taxels(f, p) + 0.01 * torch.randn(64, 16, 3, generator=gen, dtype=torch.float64))
    taxels = taxels.detach().reshape(4, 16, 16, 3)
    full = m.taxels_to_cop(taxels)
    old = cop_module.CHUNK_FRAMES
    try:
        cop_module.CHUNK_FRAMES = 10
        chunked = m.taxels_to_cop(taxels)
    finally:
        cop_module.CHUNK_FRAMES = old
    assert chunked.force.shape == (4, 16, 3) and chunked.active.shape == (4, 16)
    for k in ("force", "point", "normal", "active"):
        assert torch.equal(getattr(chunked, k), getattr(full, k)) or torch.allclose(
            getattr(chunked, k).double(), getattr(full, k).double(), atol=1e-15, rtol=0)
