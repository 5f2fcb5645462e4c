"""XELA module geometry and the whole-hand stream map (hardware.md §2, §4)."""

import csv
from importlib import resources

import numpy as np
import pytest
import torch

from copskin.tactile import SensorArray, xela
from copskin.tactile import xela_tip as tip

EXPECTED = {  # name: (id, model, taxels)
    **{f"{f}_{p}": (f"{d}{j}", m, n)
       for f, d in (("index", 1), ("middle", 2), ("ring", 3))
       for j, (p, m, n) in enumerate((("proximal_a", "uSPa44", 16), ("proximal_b", "uSPa44", 16),
                                      ("middle", "uSPa44", 16), ("tip", "uSCuAH", 30)))},
    "thumb_middle": ("01", "uSPa44", 16), "thumb_distal": ("02", "uSPa44", 16),
    "thumb_tip": ("03", "uSCuAH", 30),
    "palm_1": ("51", "uSPa46", 24), "palm_2": ("52", "uSPa46", 24), "palm_3": ("53", "uSPa46", 24),
}


def _nn(pos):
    d = np.linalg.norm(pos[:, None] - pos[None], axis=-1)
    np.fill_diagonal(d, np.inf)
    return d.min(1)


def test_hand_modules_ids_models_counts():
    hand = xela.allegro_right()
    assert len(hand) == 18
    assert sum(a.num_taxels for a in hand.values()) == 368 == xela.NUM_TAXELS
    assert list(hand) == list(xela.module_names())
    for name, arr in hand.items():
        assert (arr.name, arr.module_id, arr.model, arr.num_taxels) == (name, *EXPECTED[name])
    assert list(hand)[:4] == ["index_proximal_a", "index_proximal_b", "index_middle", "index_tip"]
    assert list(hand)[-3:] == ["palm_1", "palm_2", "palm_3"]


def test_patch_positions_and_pitch():
    a = xela.patch4x4()
    assert a.pitch == pytest.approx(4.6667e-3)
    np.testing.assert_allclose(_nn(a.positions_np), 4.6667e-3, atol=1e-12)
    # taxel 1 (k=0): c=1, r=4; taxel 16 (k=15): c=4, r=1
    np.testing.assert_allclose(a.positions_np[0], [5.3667e-3, 18.8168e-3, 4.0e-3], atol=1e-12)
    np.testing.assert_allclose(a.positions_np[15], [19.3668e-3, 4.8167e-3, 4.0e-3], atol=1e-12)
    np.testing.assert_allclose(a.positions_np.mean(0), [12.36675e-3, 11.81675e-3, 4.0e-3], atol=1e-9)
    assert a.grid[0] == (0, 1, 2, 3) and a.grid[3] == (12, 13, 14, 15)
    assert len(a.neighbors[5]) == 8 and len(a.neighbors[0]) == 3  # diagonals at 6.6 mm included


def test_palm_positions_and_pitch():
    a = xela.palm4x6()
    assert a.pitch == pytest.approx(7.205e-3)
    np.testing.assert_allclose(_nn(a.positions_np), 7.17e-3, atol=1e-12)  # the y pitch is the smaller
    np.testing.assert_allclose(np.diff(a.positions_np[:6, 0]), 7.24e-3, atol=1e-12)
    np.testing.assert_allclose(a.positions_np[0], [-16.46e-3, 10.88e-3, 5e-3], atol=1e-12)
    np.testing.assert_allclose(a.positions_np[23], [19.74e-3, -10.63e-3, 5e-3], atol=1e-12)
    assert len(a.grid) == 4 and all(len(r) == 6 for r in a.grid)


@pytest.mark.parametrize("name", ["index_proximal_a", "thumb_tip", "palm_2"])
def test_unit_normals_proper_rotations(name):
    a = xela.allegro_right()[name]
    n, R = a.normals_np, a.rotations_np
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.einsum("nji,njk->nik", R, R), np.tile(np.eye(3), (len(n), 1, 1)), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)
    np.testing.assert_allclose(R[:, :, 2], -n, atol=1e-12)


def test_flat_normals_point_into_the_module():
    for a in (xela.patch4x4(), xela.palm4x6()):
        np.testing.assert_array_equal(a.normals_np, np.tile([0.0, 0.0, -1.0], (a.num_taxels, 1)))
        np.testing.assert_array_equal(a.rotations_np, np.tile(np.eye(3), (a.num_taxels, 1, 1)))


def test_tip_surface_refit_matches_constants_and_fits():
    params, res = tip.fit_tip_surface()
    np.testing.assert_allclose(params, tip.TIP_SURFACE, atol=1e-10)  # 0.1 µm
    rms = float(np.sqrt(np.mean(res ** 2)))
    assert rms < 0.2e-3 and np.abs(res).max() < 0.3e-3  # measured 0.145 mm / 0.238 mm
    # residual is a distance: a point moved 1 mm outward along the normal reads ≈ +1 mm
    p = tip.tip_positions()
    n = tip.surface_normals(params, p)
    moved = tip.surface_residuals(params, p + 1e-3 * n) - tip.surface_residuals(params, p)
    np.testing.assert_allclose(moved, 1e-3, atol=0.1e-3)


def test_tip_normals_from_surface_inward():
    a = xela.fingertip()
    np.testing.assert_allclose(a.normals_np, -tip.surface_normals(tip.TIP_SURFACE, a.positions_np), atol=1e-15)
    # inward: from each taxel, the normal points toward the pad's axis (z0 below the taxels)
    axis = np.array([0.0, 0.0, tip.TIP_SURFACE[2]])
    assert np.all(((axis - a.positions_np) * a.normals_np).sum(1) > 0)
    # top-centre taxel 15 faces (almost) straight up, side taxel 5 sideways
    assert -a.normals_np[14, 2] > 0.95 and -a.normals_np[4, 0] > 0.95
    assert 6.0e-3 < a.pitch < 7.0e-3


def test_tip_angle_orders():
    stats = {o: (np.median(tip.angle_agreement(o)), tip.angle_agreement(o).max()) for o in tip.ANGLE_ORDERS}
    med, mx = stats[tip.CHOSEN_ORDER]
    # angles are whole degrees and positions 0.1 mm; measured median 6.2°, max 10.4°
    assert med < 7.0 and mx < 11.0
    for o, (m2, x2) in stats.items():
        assert med <= m2 + 1e-9 and mx <= x2 + 1e-9, o
    assert stats["zyx"][1] > 25.0 and stats["intrinsic"][1] > 25.0  # taxel 1's rz 30 ignored there


def test_tip_rotation_x_axis_follows_angles():
    R = xela.fingertip().rotations_np
    xa = tip.angle_rotations()[:, :, 0]
    ang = np.degrees(np.arccos(np.clip((R[:, :, 0] * xa).sum(1), -1, 1)))
    assert ang.max() < 11.0  # only the Gram–Schmidt tilt, bounded by the normal disagreement


def test_tip_mirror_symmetry():
    a = xela.fingertip()
    mirror = {}
    for row in tip.TIP_GRID:
        for j, k in enumerate(row):
            if k >= 0:
                mirror[k] = row[5 - j]
    assert sorted(mirror) == list(range(30)) and all(mirror[mirror[k]] == k for k in mirror)
    M = np.diag([-1.0, 1.0, 1.0])
    for k, m in mirror.items():
        np.testing.assert_allclose(a.positions_np[m], M @ a.positions_np[k], atol=1e-15)
        np.testing.assert_allclose(a.normals_np[m], M @ a.normals_np[k], atol=1e-12)
    assert a.neighbors[9] == tuple(sorted(mirror[j] for j in a.neighbors[15]))


@pytest.mark.parametrize("builder", [xela.patch4x4, xela.palm4x6, xela.fingertip])
def test_yaml_round_trip(builder, tmp_path):
    a = builder("m", "42")
    path = tmp_path / "m.yaml"
    a.to_yaml(path)
    b = SensorArray.from_yaml(path)
    for attr in ("positions_np", "normals_np", "rotations_np"):
        np.testing.assert_array_equal(getattr(a, attr), getattr(b, attr))
    assert (b.neighbors, b.grid, b.pitch, b.module_id, b.model) == (a.neighbors, a.grid, a.pitch, "42", a.model)


def test_stream_order_matches_csv():
    order = xela.stream_order()
    assert len(order) == 368 and len(set(order)) == 368
    hand = xela.allegro_right()
    assert set(order) == {(n, k) for n, a in hand.items() for k in range(a.num_taxels)}
    assert order[0] == ("thumb_tip", 1) and order[4] == ("thumb_tip", 0)
    assert order[75] == ("index_proximal_b", 15)  # x1 patches stream 16..01
    assert order[367] == ("ring_tip", 29)
    text = resources.files("copskin.tactile").joinpath("data/whole_hand_stream_order.csv").read_text()
    by_id = {a.module_id: n for n, a in hand.items()}
    rows = list(csv.DictReader(text.splitlines()))
    assert [(by_id[r["module_id"]], int(r["taxel_number"]) - 1) for r in rows] == list(order)
    idx = xela.stream_indices()
    assert all(order[s] == (n, k) for n, ix in idx.items() for k, s in enumerate(ix))


@pytest.mark.parametrize("kind", ["numpy", "torch"])
def test_stream_round_trip(kind):
    rng = np.random.default_rng(0)
    x = rng.standard_normal((2, 5, 368, 3))
    if kind == "torch":
        x = torch.from_numpy(x).requires_grad_(True)
    d = xela.stream_to_modules(x)
    assert list(d) == list(xela.module_names())
    assert tuple(d["palm_3"].shape) == (2, 5, 24, 3) and tuple(d["ring_tip"].shape) == (2, 5, 30, 3)
    # the known rows: stream 0 is thumb_tip taxel 2 (k=1), stream 75 index_proximal_b taxel 16
    x_np = x.detach().numpy() if kind == "torch" else x
    tip_np = d["thumb_tip"].detach().numpy() if kind == "torch" else d["thumb_tip"]
    np.testing.assert_array_equal(tip_np[:, :, 1], x_np[:, :, 0])
    pb = d["index_proximal_b"]
    np.testing.assert_array_equal((pb.detach().numpy() if kind == "torch" else pb)[:, :, 15], x_np[:, :, 75])
    y = xela.modules_to_stream(d)
    if kind == "torch":
        assert isinstance(y, torch.Tensor)
        y.sum().backward()
        np.testing.assert_array_equal(x.grad.numpy(), np.ones((2, 5, 368, 3)))
        y, x = y.detach().numpy(), x.detach().numpy()
    np.testing.assert_array_equal(y, x)


def test_stream_errors_name_the_argument():
    with pytest.raises(ValueError, match="stream_to_modules x"):
        xela.stream_to_modules(np.zeros((367, 3)))
    d = xela.stream_to_modules(np.zeros((368, 3)))
    bad = dict(d, index_tip=np.zeros((29, 3)))
    with pytest.raises(ValueError, match=r"d\['index_tip'\]"):
        xela.modules_to_stream(bad)
    with pytest.raises(ValueError, match="missing modules"):
        xela.modules_to_stream({k: v for k, v in d.items() if k != "palm_1"})
    with pytest.raises(ValueError, match="leading shape"):
        xela.modules_to_stream(dict(d, palm_1=np.zeros((2, 24, 3))))
    with pytest.raises(ValueError, match="mixes"):
        xela.modules_to_stream(dict(d, palm_1=torch.zeros(24, 3)))


def test_module_slices_are_the_hardware_layouts_module_order():
    from copskin.hardware.layout import Layout
    from copskin.tactile.xela import NUM_TAXELS, allegro_right, module_names, module_slices

    sl, lay, arrays = module_slices(), Layout.allegro_right(), allegro_right()
    assert list(sl) == list(module_names()) and sl["index_proximal_a"] == slice(0, 16)
    assert sl["palm_3"].stop == NUM_TAXELS == 368
    for name, s in sl.items():
        assert s == lay.slice(name) and s.stop - s.start == arrays[name].num_taxels
