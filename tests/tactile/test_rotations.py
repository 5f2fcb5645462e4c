"""R9+SVD projection: closest rotation, determinant correction, finite gradients."""

import math

import pytest
import torch

from copskin.tactile.rotations import (RotationParameters, geodesic_angle, random_rotation,
                                       rotation_about, svd_project)


def test_rotations_are_fixed_points(gen):
    R = random_rotation((10,), math.pi, generator=gen)
    torch.testing.assert_close(svd_project(R), R, atol=1e-12, rtol=0)
    torch.testing.assert_close(svd_project(torch.eye(3, dtype=torch.float64)),
                               torch.eye(3, dtype=torch.float64), atol=1e-12, rtol=0)


def test_projection_is_the_closest_rotation(gen):
    # P = R S with S symmetric positive definite: the polar factor R is the closest rotation
    R = random_rotation((6,), math.pi, generator=gen)
    A = torch.randn(6, 3, 3, generator=gen, dtype=torch.float64)
    S = A @ A.transpose(-1, -2) + 0.5 * torch.eye(3, dtype=torch.float64)
    Q = svd_project(R @ S)
    torch.testing.assert_close(Q, R, atol=1e-10, rtol=0)
    # and no random rotation is closer to P in Frobenius norm
    P = torch.randn(3, 3, generator=gen, dtype=torch.float64)
    best = (svd_project(P) - P).norm()
    others = random_rotation((2000,), math.pi, generator=gen)
    assert float(best) <= float((others - P).norm(dim=(-2, -1)).min()) + 1e-12


def test_determinant_correction(gen):
    reflection = torch.diag(torch.tensor([1.0, 1.0, -1.0], dtype=torch.float64))
    P = random_rotation((5,), math.pi, generator=gen) @ reflection
    Q = svd_project(P)
    torch.testing.assert_close(torch.linalg.det(Q), torch.ones(5, dtype=torch.float64), atol=1e-12, rtol=0)
    torch.testing.assert_close(Q.transpose(-1, -2) @ Q, torch.eye(3, dtype=torch.float64).expand(5, 3, 3),
                               atol=1e-12, rtol=0)


@pytest.mark.parametrize("at_identity", [True, False])
def test_gradients_finite_at_rotations(gen, at_identity):
    init = torch.eye(3, dtype=torch.float64).expand(4, 3, 3) if at_identity else \
        random_rotation((4,), math.pi, generator=gen)
    params = RotationParameters(init)
    target = random_rotation((4,), 0.3, generator=gen) @ init
    loss = ((params() - target) ** 2).sum()
    loss.backward()
    assert bool(torch.isfinite(params.raw.grad).all())
    assert float(params.raw.grad.abs().max()) > 1e-3  # a real, non-zero gradient
    # the naive SVD backward is NaN exactly there (why roma is used)
    P = init.clone().requires_grad_(True)
    U, _, Vh = torch.linalg.svd(P)
    ((U @ Vh - target) ** 2).sum().backward()
    assert not bool(torch.isfinite(P.grad).all())


def test_fitting_recovers_a_rotation(gen):
    true = random_rotation((8,), 0.5, generator=gen)
    params = RotationParameters(torch.eye(3, dtype=torch.float64).expand(8, 3, 3))
    opt = torch.optim.Adam(params.parameters(), lr=0.05)
    x = torch.randn(8, 50, 3, generator=gen, dtype=torch.float64)
    y = torch.einsum("nij,nsj->nsi", true, x)
    for _ in range(300):
        opt.zero_grad()
        loss = ((torch.einsum("nij,nsj->nsi", params(), x) - y) ** 2).mean()
        loss.backward()
        opt.step()
    assert float(geodesic_angle(params().detach(), true).max()) < math.radians(0.5)


def test_rotation_about_and_geodesic(gen):
    axis = torch.tensor([0.0, 0.0, 2.0], dtype=torch.float64)
    R = rotation_about(axis, torch.tensor(math.pi / 2, dtype=torch.float64))
    torch.testing.assert_close(R @ torch.tensor([1.0, 0, 0], dtype=torch.float64),
                               torch.tensor([0.0, 1.0, 0], dtype=torch.float64), atol=1e-12, rtol=0)
    assert abs(float(geodesic_angle(R, torch.eye(3, dtype=torch.float64))) - math.pi / 2) < 1e-9


def test_bad_input():
    with pytest.raises(ValueError, match="p"):
        svd_project(torch.zeros(3, 4))
    bad = torch.eye(3)
    bad[0, 0] = float("nan")
    with pytest.raises(ValueError, match="NaN"):
        svd_project(bad)
