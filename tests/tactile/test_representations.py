"""The seven encodings, their layout, masking, and the batched multi-module CoP."""

import pytest
import torch

from copskin.tactile.cop import CoPModel, CoPResult
from copskin.tactile.multi import MultiCoPModel
from copskin.tactile.surface import idw_normal
from copskin.tactile.representations import (REPRESENTATIONS, encode, layout, mask_taxels,
                                             obs_dim)

TIP_COUNTS = [30, 30, 30, 30]


@pytest.mark.parametrize("name, dim", [("base", 0), ("bin", 4), ("mag", 4), ("vec", 12),
                                       ("pos", 12), ("cop", 24), ("taxel", 360)])
def test_dimensions_of_the_paper(name, dim):
    assert obs_dim(name, TIP_COUNTS) == dim
    assert len(layout(name, ["a", "b", "c", "d"], TIP_COUNTS)) == dim


def _result():
    force = torch.tensor([[[0.0, 0.0, -2.0], [0.0, 0.0, 0.0]], [[3.0, 4.0, 0.0], [0.0, 1.0, 0.0]]])
    point = torch.tensor([[[1e-3, 2e-3, 3e-3], [0.0, 0.0, 0.0]], [[4e-3, 5e-3, 6e-3], [7e-3, 8e-3, 9e-3]]])
    active = torch.tensor([[True, False], [True, True]])
    return CoPResult(force=force, point=point, normal=torch.zeros_like(force), active=active)


def test_encodings_hold_the_right_numbers():
    r = _result()
    torch.testing.assert_close(encode("bin", r), torch.tensor([[1.0, 0.0], [1.0, 1.0]]))
    torch.testing.assert_close(encode("mag", r), torch.tensor([[2.0, 0.0], [5.0, 1.0]]))
    cop = encode("cop", r)
    assert cop.shape == (2, 12)
    names = layout("cop", ["m0", "m1"], [16, 16])
    assert names[3] == "m0/px" and names[6] == "m1/fx"
    assert float(cop[1, names.index("m1/py")]) == pytest.approx(8e-3)
    assert float(cop[1, names.index("m0/fy")]) == pytest.approx(4.0)
    torch.testing.assert_close(encode("vec", r), r.force.flatten(-2))
    torch.testing.assert_close(encode("pos", r), r.point.flatten(-2))
    assert encode("base", r).shape == (2, 0)
    taxels = [torch.arange(6.0).reshape(2, 3), 10 + torch.arange(3.0).reshape(1, 3)]
    t = encode("taxel", taxel_forces=taxels)
    assert t.tolist() == [0, 1, 2, 3, 4, 5, 10, 11, 12]
    assert layout("taxel", ["a", "b"], [2, 1])[4] == "a/1/y"


def test_encode_errors():
    with pytest.raises(ValueError, match="representation"):
        encode("rgb", _result())
    with pytest.raises(ValueError, match="taxel_forces"):
        encode("taxel", _result())
    assert set(REPRESENTATIONS) == {"base", "bin", "mag", "vec", "pos", "taxel", "cop"}


def test_mask_drops_exactly_the_fraction(gen):
    f = torch.ones(50, 30, 3)
    masked, valid = mask_taxels(f, 0.4, generator=gen)
    assert bool((valid.sum(-1) == 18).all())  # round(0.4 * 30) = 12 dropped per frame
    assert float(masked[~valid].abs().max()) == 0.0 and bool((masked[valid] == 1).all())
    # a fresh subset per frame
    assert not bool((valid[0] == valid[1]).all() and (valid[1] == valid[2]).all())
    with pytest.raises(ValueError, match="fraction"):
        mask_taxels(f, 1.5)


@pytest.mark.parametrize("grouping", ["type", "pad"])
@pytest.mark.parametrize("method", ["paper", "refined"])
def test_multi_module_model_matches_single_models(grid, curved, gen, method, grouping):
    arrays = [grid, curved, grid.transformed(torch.eye(3).double(), (0.0, 0.0, 0.01))]
    multi = MultiCoPModel(arrays, method=method, grouping=grouping)
    singles = [CoPModel(a, method=method) for a in arrays]
    forces = []
    for a, m in zip(arrays, singles):
        p = a.sample_surface(5, generator=gen)
        pos, nrm = a.geometry(torch.float64)
        f = 0.8 * idw_normal(p, pos, nrm, 1e-7) + torch.tensor([0.1, -0.1, 0.0], dtype=torch.float64)
        forces.append(m.cop_to_taxels(f, p).detach())
    res = multi.taxels_to_cop(forces)
    assert res.force.shape == (5, 3, 3)
    for j, (m, f) in enumerate(zip(singles, forces)):
        r = m.taxels_to_cop(f)
        torch.testing.assert_close(res.point[:, j], r.point.detach(), atol=1e-12, rtol=0)
        torch.testing.assert_close(res.force[:, j], r.force.detach(), atol=1e-12, rtol=0)
        assert bool((res.active[:, j] == r.active).all())
    back = multi.cop_to_taxels(res.force, res.point)
    for j, m in enumerate(singles):
        torch.testing.assert_close(back[j], m.cop_to_taxels(res.force[:, j], res.point[:, j]).detach(),
                                   atol=1e-12, rtol=0)


def test_idle_hand_reads_inactive_at_the_default_threshold(gen):
    """ε = 0.025 N is five σ of 5 mN per-axis noise: an idle hand is inactive in > 99 % of frames."""
    from copskin.tactile import xela

    hand = xela.allegro_right()
    frames = [0.005 * torch.randn(2000, a.num_taxels, 3, generator=gen) for a in hand.values()]
    for method in ("paper", "refined"):
        res = MultiCoPModel(hand, method=method).taxels_to_cop(frames)
        assert float(res.active.any(-1).float().mean()) < 0.01
    # the refined estimate of a false contact stays at the noise level (it keeps its point on
    # the array); the paper's can reach ~0.6 N when two far-apart taxels fire (docs/cop.md)
    assert float(res.force.norm(dim=-1).max()) < 0.1


@pytest.mark.parametrize("method", ["paper", "refined"])
def test_padded_and_typed_grouping_agree_with_masks(gen, method):
    from copskin.tactile import xela

    hand = xela.allegro_right()
    forces = [0.01 * torch.randn(3, a.num_taxels, 3, generator=gen, dtype=torch.float64) for a in hand.values()]
    forces[3][:, 10] += hand["index_tip"].normals[10]
    forces[16][:, 5] += 0.5 * hand["palm_2"].normals[5]
    masked, valid = zip(*(mask_taxels(f, 0.4, generator=gen) for f in forces))
    a = MultiCoPModel(hand, method=method, grouping="type").taxels_to_cop(list(masked), list(valid))
    b = MultiCoPModel(hand, method=method, grouping="pad").taxels_to_cop(list(masked), list(valid))
    assert bool((a.active == b.active).all())
    torch.testing.assert_close(b.point, a.point, atol=1e-12, rtol=0)
    torch.testing.assert_close(b.force, a.force, atol=1e-12, rtol=0)
    with pytest.raises(ValueError, match="batch shape"):
        MultiCoPModel(hand).taxels_to_cop([f[0] if i == 2 else f for i, f in enumerate(forces)])
