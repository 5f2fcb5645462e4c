"""Peg and hole geometry: 10 % clearance, convex pieces, and MuJoCo's own collision."""

import math

import numpy as np
import pytest

from copskin.tasks import shapes as S


def _support(profile, direction):
    """max over vertices of v·d: the polygon's support function."""
    return float(np.max(profile @ direction))


def _edges(poly):
    n = len(poly)
    for k in range(n):
        a, b = poly[k], poly[(k + 1) % n]
        t = (b - a) / np.linalg.norm(b - a)
        yield a, b, np.array([t[1], -t[0]])


@pytest.mark.parametrize("shape", S.SHAPES)
def test_profiles_convex_ccw_and_contain_handle(shape):
    from scipy.spatial import ConvexHull

    for poly in (S.head_profile(shape), S.hole_profile(shape)):
        hull = ConvexHull(poly)
        assert len(hull.vertices) == len(poly)  # every vertex is a hull vertex: strictly convex
        area2 = np.sum(poly[:, 0] * np.roll(poly[:, 1], -1) - np.roll(poly[:, 0], -1) * poly[:, 1])
        assert area2 > 0  # counter-clockwise
    head = S.head_profile(shape)
    inradius = min(-float(a @ -n) for a, _, n in _edges(head))  # distance of each edge line from 0
    assert inradius > S.HANDLE_RADIUS


@pytest.mark.parametrize("shape", S.SHAPES)
def test_hole_is_ten_percent_larger(shape):
    head, hole = S.head_profile(shape), S.hole_profile(shape)
    angles = np.linspace(0, 2 * math.pi, 360, endpoint=False)
    dirs = np.stack([np.cos(angles), np.sin(angles)], axis=-1)
    # support function ratio in x and y: exactly 1.1 for polygons; for curves the hole polygon
    # circumscribes 1.1 x the true curve, and the head is inscribed in it
    h = np.array([_support(head, d) for d in dirs])
    q = np.array([_support(hole, d) for d in dirs])
    if shape in ("circle", "ellipse"):
        a, b = (15e-3, 15e-3) if shape == "circle" else (18e-3, 12e-3)
        true = np.sqrt((a * dirs[:, 0]) ** 2 + (b * dirs[:, 1]) ** 2)  # support of the true ellipse
        assert np.all(q >= S.CLEARANCE * true - 1e-12)
        assert np.all(q <= S.CLEARANCE * true / math.cos(math.pi / S.CURVE_SEGMENTS) + 1e-12)
        assert np.all(h <= true + 1e-12) and np.all(h >= true * math.cos(math.pi / S.CURVE_SEGMENTS) - 1e-12)
        # width in x and y: 10 % larger to within the polygon approximation (0.5 %)
        for axis in (0, 1):
            ratio = np.ptp(hole[:, axis]) / np.ptp(head[:, axis])
            assert 1.1 <= ratio < 1.1 / math.cos(math.pi / S.CURVE_SEGMENTS) ** 2 + 1e-9
    else:
        np.testing.assert_allclose(q, S.CLEARANCE * h, rtol=1e-12)
        np.testing.assert_allclose(np.ptp(hole, axis=0) / np.ptp(head, axis=0), [1.1, 1.1], rtol=1e-12)


@pytest.mark.parametrize("shape", S.SHAPES)
def test_walls_are_boxes_outside_the_hole_and_close_it(shape):
    from copskin.robot.spatial import rot_z

    hole = S.hole_profile(shape)
    walls = S.wall_boxes(shape)
    assert len(walls) == len(hole)
    corners = np.array([[sx, sy] for sx in (-1, 1) for sy in (-1, 1)])
    for (a, b, n), w in zip(_edges(hole), walls):
        R = rot_z(w.angle)[:2, :2]
        c = w.centre[:2] + (corners * w.half[:2]) @ R.T
        # every corner of the box is in the outer half-plane of its edge (no intrusion into Q)
        assert np.all((c - a) @ n >= -1e-12)
        # the inner face lies on the edge's line
        assert abs(float((w.centre[:2] - a) @ n) - w.half[1]) < 1e-12
        assert w.half[2] == pytest.approx(S.HOLE_DEPTH / 2)
    # a ring of points just outside Q is inside some wall (the walls close the hole)
    centre_dist = np.array([max(float(p @ n) for _, _, n in _edges(hole)) for p in hole])
    assert np.all(centre_dist > 0)
    for k in range(len(hole)):
        for s in np.linspace(0, 1, 7):
            p = hole[k] * (1 - s) + hole[(k + 1) % len(hole)] * s
            p = p * (1 + 2e-3 / np.linalg.norm(p))  # 2 mm outward
            inside = False
            for w in walls:
                local = rot_z(w.angle)[:2, :2].T @ (p - w.centre[:2])
                inside |= bool(np.all(np.abs(local) <= w.half[:2] + 1e-12))
            assert inside, (shape, k, s)


def _drop(shape, angle, joint, chamfer=0.0):
    mujoco = pytest.importorskip("mujoco")
    from copskin.robot.spatial import quat_from_matrix, rot_z

    spec = mujoco.MjSpec()
    spec.compiler.degree = False
    spec.option.timestep = 0.002
    S.add_hole(spec, [shape])
    S.add_peg(spec, [shape], pos=(0, 0, S.HOLE_DEPTH + 0.003), quat=quat_from_matrix(rot_z(angle)).tolist(),
              joint=joint, chamfer=chamfer)
    model = spec.compile()
    # the heads are convex meshes: MuJoCo's hull keeps every vertex
    mid = model.geom_dataid[model.geom(S.peg_geom_names(shape)[0]).id]
    assert model.mesh_vertnum[mid] == (3 if chamfer > 0 else 2) * len(S.head_profile(shape))
    for g in S.hole_geom_names(shape):
        assert model.geom_type[model.geom(g).id] == mujoco.mjtGeom.mjGEOM_BOX
    data = mujoco.MjData(model)
    for _ in range(400):
        mujoco.mj_step(model, data)
    return data.body("peg").xpos.copy()


@pytest.mark.parametrize("shape", S.SHAPES)
@pytest.mark.parametrize("joint", ["free", "slide"])
def test_aligned_peg_reaches_the_bottom(shape, joint):
    pos = _drop(shape, 0.0, joint)
    assert abs(pos[2]) < 0.5e-3  # head bottom on the floor (z = 0 is the floor's top)
    # a symmetric head also fits after one symmetry rotation
    if S.SYMMETRY[shape]:
        assert abs(_drop(shape, S.SYMMETRY[shape], joint)[2]) < 0.5e-3


@pytest.mark.parametrize("shape", [s for s in S.SHAPES if s != "circle"])
@pytest.mark.parametrize("joint", ["free", "slide"])
def test_misaligned_peg_does_not_fit(shape, joint):
    # half the symmetry period is the worst misalignment; a square turned 90 deg is itself, so
    # it is checked at 45 deg; the others also at 90 deg
    angles = {S.SYMMETRY[shape] / 2} | ({math.pi / 2} if shape != "square" else set())
    for angle in angles:
        z = _drop(shape, angle, joint)[2]
        assert z > S.HOLE_DEPTH * 0.6, (shape, angle, z)


def test_circle_fits_at_any_angle():
    for angle in (0.3, 1.1, 2.5):
        assert abs(_drop("circle", angle, "free")[2]) < 0.5e-3


def test_bad_shape():
    with pytest.raises(ValueError, match="shape"):
        S.head_profile("star")


@pytest.mark.parametrize("shape", S.SHAPES)
def test_chamfered_tip_fits_the_hole_at_any_yaw(shape):
    """The tip's circumradius is 90 % of the hole's inradius (and the tip no larger than the head)."""
    prof = S.head_profile(shape)
    k = S.tip_scale(shape)
    assert 0.4 < k <= 1.0
    hole_in = S.inradius(S.hole_profile(shape))
    assert k * np.linalg.norm(prof, axis=1).max() <= 0.9 * hole_in * (1 + 0.01)  # curves: 32-gons


def test_chamfered_aligned_peg_reaches_the_bottom():
    for shape in S.SHAPES:
        assert abs(_drop(shape, 0.0, "free", S.CHAMFER_HEIGHT)[2]) < 0.5e-3


@pytest.mark.parametrize("shape", S.SHAPES)
def test_lead_in_pieces_form_a_closed_funnel_outside_the_hole(shape):
    """Each piece: its bottom inner edge on its hole edge, its sloped face ``w`` outside the
    edge's line at the rim, nothing inside the hole below the funnel or inside the funnel's
    free region; neighbouring pieces share their corner points (the funnel is closed)."""
    w = 0.008
    q = S.hole_profile(shape)
    pieces = S.lead_in_pieces(shape, w)
    assert len(pieces) == len(q) and S.lead_in_pieces(shape, 0.0) == []
    z0, z1 = S.HOLE_DEPTH - S.LEAD_IN_DEPTH, S.HOLE_DEPTH
    edges = list(_edges(q))
    for k, (v, (a, b, n)) in enumerate(zip(pieces, edges)):
        np.testing.assert_allclose(v[:2, :2], [a, b], atol=1e-15)
        assert np.all(np.isin(np.round(v[:, 2], 12), np.round([z0, z1], 12)))
        # the sloped face: distance from the edge's line grows linearly to w at the rim
        np.testing.assert_allclose((v[2:4, :2] - a) @ n, [w, w], atol=1e-12)
        # no vertex inside the hole's region (every point of the piece is outside this edge)
        assert np.all((v[:, :2] - a) @ n >= -1e-12)
        # the free funnel at height z is Q offset by w (z - z0) / LEAD_IN_DEPTH: the piece's
        # vertices at each height are outside every edge line offset so (no intrusion)
        for z in (z0, z1):
            off = w * (z - z0) / S.LEAD_IN_DEPTH
            pts = v[np.isclose(v[:, 2], z), :2]
            assert np.all(np.max(np.stack([(pts - a2) @ n2 for a2, _, n2 in edges]), axis=0) >= off - 1e-12)
        nxt = pieces[(k + 1) % len(q)]
        np.testing.assert_allclose(v[[1, 3, 5, 7]], nxt[[0, 2, 4, 6]], atol=1e-15)
    # the boxes below stop where the funnel starts; lead_in=0 is the plain hole
    assert all(bx.half[2] * 2 == pytest.approx(z0) for bx in S.wall_boxes(shape, w))
    for a_, b_ in zip(S.wall_boxes(shape), S.wall_boxes(shape, 0.0)):
        assert np.array_equal(a_.centre, b_.centre) and np.array_equal(a_.half, b_.half)
    with pytest.raises(ValueError, match="lead_in"):
        S.lead_in_pieces(shape, S.WALL)


def _drop_offset(shape, dx, lead_in):
    """A chamfered peg released 3 mm above the rim, its axis ``dx`` (m) off the hole's, free to
    translate (three slide joints, no rotation: a compliant grasp that keeps it upright): the
    height (m) of its frame above the floor after 0.8 s."""
    mujoco = pytest.importorskip("mujoco")

    spec = mujoco.MjSpec()
    spec.compiler.degree = False
    spec.option.timestep = 0.002
    S.add_hole(spec, [shape], lead_in=lead_in)
    body = S.add_peg(spec, [shape], pos=(dx, 0, S.HOLE_DEPTH + 0.003), chamfer=S.CHAMFER_HEIGHT, joint="slide")
    for axis in ([1.0, 0.0, 0.0], [0.0, 1.0, 0.0]):
        body.add_joint(type=mujoco.mjtJoint.mjJNT_SLIDE, axis=axis)
    model = spec.compile()
    data = mujoco.MjData(model)
    for _ in range(400):
        mujoco.mj_step(model, data)
    return float(data.body("peg").xpos[2])


@pytest.mark.parametrize("shape", ["circle", "hexagon"])
def test_the_lead_in_guides_an_offset_peg_into_its_hole(shape):
    """6 mm off the axis (the chamfered tip alone enters within ~1.5 mm): the upright peg stays
    on the plain hole's rim and slides down the lead-in's funnel to the floor."""
    assert _drop_offset(shape, 0.006, 0.0) > S.HOLE_DEPTH * 0.6
    assert abs(_drop_offset(shape, 0.006, 0.008)) < 1e-3
