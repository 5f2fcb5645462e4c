"""Frame → marker computation of the viewer (copskin.viz.markers, .touch, .kinematics)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from copskin.viz.markers import COLOR_STOPS, MarkerStyle, cop_markers, force_colors, taxel_markers


def _rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def test_taxel_markers_of_a_known_pattern():
    style = MarkerStyle(force_max=0.4, dot_min=0.001, dot_max=0.003, taxel_arrow=0.02)
    R = np.stack([np.eye(3), _rz(math.pi / 2)])
    p = np.array([[0.0, 0.0, 0.0], [0.1, 0.2, 0.3]])
    module_of = np.array([0, 1, 1, 1])
    x_s = np.array([[0.01, 0.0, 0.0], [0.01, 0.0, 0.0], [0.0, 0.02, 0.001], [0.0, 0.0, 0.0]])
    f_s = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.8], [0.2, 0.0, 0.0], [0.0, -0.1, 0.0]])
    m = taxel_markers(R, p, module_of, x_s, f_s, style)
    # positions p + R x: module 1 is turned 90 deg about z, so x_S -> y_W and y_S -> -x_W
    np.testing.assert_allclose(m.positions, [[0.01, 0, 0], [0.1, 0.21, 0.3], [0.08, 0.2, 0.301], [0.1, 0.2, 0.3]],
                               atol=1e-12)
    np.testing.assert_allclose(m.forces, [[0, 0, 0], [0, 0, 0.8], [0, 0.2, 0], [0.1, 0, 0]], atol=1e-12)
    np.testing.assert_allclose(m.levels, [0.0, 1.0, 0.5, 0.25])  # |f| / force_max, clipped
    np.testing.assert_allclose(m.radii, [0.001, 0.003, 0.002, 0.0015])
    assert m.colors.dtype == np.uint8
    assert tuple(m.colors[0]) == COLOR_STOPS[0][1]  # at rest: grey
    assert tuple(m.colors[1]) == COLOR_STOPS[-1][1]  # at force_max and above: red
    assert tuple(m.colors[3]) == COLOR_STOPS[1][1]  # level 0.25: the yellow stop
    # level 0.5 lies 0.25/0.35 of the way from the yellow (0.25) to the orange (0.6) stop
    y, o = np.array(COLOR_STOPS[1][1]), np.array(COLOR_STOPS[2][1])
    np.testing.assert_array_equal(m.colors[2], np.rint(y + (o - y) * (0.25 / 0.35)).astype(np.uint8))
    # segments end on the taxel and start k * f_W before it (along the force on the link)
    np.testing.assert_allclose(m.segments[:, 1], m.positions)
    np.testing.assert_allclose(m.segments[1, 0], m.positions[1] - [0, 0, 0.016])
    np.testing.assert_allclose(m.segments[2, 0], m.positions[2] - [0, 0.004, 0])


def test_force_colors_is_monotonic_in_red_and_clips():
    c = force_colors(np.linspace(-1, 2, 301)).astype(int)
    assert tuple(c[0]) == COLOR_STOPS[0][1] and tuple(c[-1]) == COLOR_STOPS[-1][1]
    hot = c[:, 0] - c[:, 1]  # red minus green grows with the force
    assert np.all(np.diff(hot) >= 0)


def test_cop_markers_arrows_only_for_active_modules():
    R = np.stack([np.eye(3), _rz(math.pi)])
    p = np.array([[0.0, 0.0, 0.0], [0.0, 0.1, 0.0]])
    F = np.array([[0.0, 0.0, 1.0], [0.5, 0.0, 0.0]])
    P = np.array([[0.0, 0.0, 0.01], [0.01, 0.0, 0.0]])
    m = cop_markers(R, p, F, P, np.array([False, True]), MarkerStyle(cop_arrow=0.03))
    np.testing.assert_array_equal(m.rows, [1])
    np.testing.assert_allclose(m.points[1], [-0.01, 0.1, 0.0], atol=1e-12)
    np.testing.assert_allclose(m.arrows[0], [[-0.01 + 0.015, 0.1, 0.0], [-0.01, 0.1, 0.0]], atol=1e-12)
    none = cop_markers(R, p, F, P, np.zeros(2, bool))
    assert none.arrows.shape == (0, 2, 3)


@pytest.mark.parametrize("kw, name", [
    (dict(forces_s=np.full((4, 3), np.nan)), "forces_s"),
    (dict(forces_s=np.zeros((3, 3))), "forces_s"),
    (dict(module_of=np.array([0, 1, 2, 0])), "module_of"),
    (dict(R_ws=np.zeros((2, 3))), "R_ws"),
])
def test_bad_marker_input_names_the_argument(kw, name):
    args = dict(R_ws=np.stack([np.eye(3)] * 2), p_ws=np.zeros((2, 3)), module_of=np.array([0, 0, 1, 1]),
                positions_s=np.zeros((4, 3)), forces_s=np.zeros((4, 3)))
    args.update(kw)
    with pytest.raises(ValueError, match=name):
        taxel_markers(**args)
    with pytest.raises(ValueError, match="force_max"):
        MarkerStyle(force_max=0.0)


@pytest.fixture(scope="module")
def hand():
    pytest.importorskip("mujoco")
    from copskin.viz.kinematics import HandKinematics
    from copskin.viz.touch import TouchModel

    return HandKinematics(), TouchModel()


def test_taxel_positions_agree_with_the_models_taxel_sites(hand):
    """markers' p_WS + R_WS x_S equals MuJoCo's own taxel/<module>/<k> site positions at a pose."""
    kin, touch = hand
    q = np.array([0.1, 0.5, 0.4, 0.3, 0.0, 0.8, 0.2, 0.1, -0.1, 0.3, 0.9, 0.5, 0.9, 0.4, 0.6, 0.2])
    pose = kin.pose(q)
    view = touch.compute(np.zeros((touch.num_taxels, 3)), pose)
    ids = [kin.model.site(f"taxel/{m}/{k}").id for m, n in zip(touch.modules, touch.counts) for k in range(n)]
    np.testing.assert_allclose(view.taxels.positions, kin.data.site_xpos[ids], atol=1e-9)
    assert not view.cop_active.any() and view.cop.arrows.shape == (0, 2, 3)
    with pytest.raises(ValueError, match="q"):
        kin.pose(np.zeros(15))


def test_cop_arrow_is_taxels_to_cop_in_the_world(hand):
    """A press on index_tip made with cop_to_taxels: the arrow's head is R_WS P + p_WS with P
    the module's own taxels_to_cop, its tail k_cop F_W before it; other modules stay off."""
    from copskin.tactile.cop import CoPModel

    kin, touch = hand
    arr = touch.arrays["index_tip"]
    model = CoPModel(arr, learnable=False)
    force = torch.tensor([0.1, -0.05, 0.0], dtype=torch.float64) + 0.8 * (-arr.normals[12].double())
    taxels = model.cop_to_taxels(-force, arr.positions[12].double()).detach().numpy()  # a press: f.n > 0
    forces = np.zeros((touch.num_taxels, 3))
    row = touch.modules.index("index_tip")
    forces[touch.offsets[row]:touch.offsets[row + 1]] = taxels
    pose = kin.pose(None)
    view = touch.compute(forces, pose)
    ref = model.taxels_to_cop(torch.as_tensor(taxels))
    np.testing.assert_array_equal(view.cop.rows, [row])
    np.testing.assert_allclose(view.cop_force[row], ref.force.numpy(), atol=1e-9)
    np.testing.assert_allclose(view.cop_point[row], ref.point.numpy(), atol=1e-9)
    R, p = pose.module_R[row], pose.module_p[row]
    head = p + R @ ref.point.numpy()
    np.testing.assert_allclose(view.cop.arrows[0, 1], head, atol=1e-9)
    np.testing.assert_allclose(view.cop.arrows[0, 0], head - touch.style.cop_arrow * (R @ ref.force.numpy()), atol=1e-9)
    assert view.module_force[row] == pytest.approx(float(ref.force.norm()))
    # the taxel markers light up on that module only
    lit = np.nonzero(view.taxels.levels > 0.05)[0]
    assert len(lit) > 0 and np.all(touch.module_of[lit] == row)
