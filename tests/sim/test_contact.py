"""Simulated CoP against a probe pressing with a known force, and MuJoCo's Jacobian."""

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from copskin.robot import allegro, pads  # noqa: E402
from copskin.robot.hand_data import MODULE_PLACEMENTS  # noqa: E402
from copskin.sim import probe  # noqa: E402
from copskin.sim.contact import SimCoP  # noqa: E402

TARGETS = [
    ("index_tip", 0.0, 0.0, 1.0),        # front of the curved pad
    ("index_tip", 0.6, 0.3, 1.5),        # side, toward the tip
    ("index_proximal_a", 0.5, -0.5, 2.0),  # phalanx patch, off centre
    ("index_middle", 0.0, 0.0, 0.5),
    ("palm_1", 0.3, -0.4, 1.0),          # palm patch
    ("thumb_tip", 0.0, 0.2, 1.0),
    ("middle_tip", 0.0, 0.0, 0.0),       # probe held off the pad: no contact
]


@pytest.fixture(scope="module")
def result():
    return probe.press(TARGETS)


def test_press_force_and_point(result):
    for i, (module, *_rest, force) in enumerate(TARGETS):
        row = result.row(i)
        if force == 0:
            continue
        assert row["active"], row
        assert row["force_err_pct"] < 2.0, row
        assert row["point_err_mm"] < 1.0, row
        assert row["other_active"] == 0, row  # no other module reports this press
        k = result.modules.index(module)
        on_pad = pads.pad_distance(MODULE_PLACEMENTS[module].kind, result.contact.point[i, k])
        assert on_pad < 0.5e-3


def test_no_contact_is_inactive_and_zero(result):
    i = len(TARGETS) - 1
    c = result.contact
    assert not c.active[i].any()
    assert np.all(c.force[i] == 0) and np.all(c.point[i] == 0)
    assert np.isfinite(c.normal).all()


def test_frames_and_normal_projection(result):
    """Sensor-frame force = R_Sᵀ f_W; the normal-only force is (f·n) n with f·n > 0 for a press."""
    m = result.model
    full = SimCoP(m, normal_only=False)
    normal = SimCoP(m, normal_only=True)
    sd, xpos, xmat = (result.batch.bind(k) for k in ("sensordata", "site_xpos", "site_xmat"))
    cf, cn = full(sd, xpos, xmat), normal(sd, xpos, xmat)
    for i, (module, _u, _v, force) in enumerate(TARGETS[:-1]):
        k = full.modules.index(module)
        R = xmat[i, m.site(f"module/{module}").id].reshape(3, 3)
        assert np.allclose(cf.force[i, k], R.T @ cf.force_w[i, k], atol=1e-12)
        p = result.presses[i]
        assert np.allclose(cf.force[i, k], force * (R.T @ p.n_w), atol=0.02 * force)
        n = cn.normal[i, k]
        fn = cf.force[i, k] @ n
        assert fn > 0.98 * force
        assert np.allclose(cn.force[i, k], fn * n, atol=1e-12)
        assert np.allclose(cn.point[i, k], cf.point[i, k])


def test_any_leading_batch_shape(result):
    m = result.model
    reader = SimCoP(m)
    sd, xpos, xmat = (np.asarray(result.batch.bind(k)) for k in ("sensordata", "site_xpos", "site_xmat"))
    flat = reader(sd, xpos, xmat)
    n = len(TARGETS) - 1
    nested = reader(sd[:n].reshape(n, 1, -1), xpos[:n].reshape(n, 1, *xpos.shape[1:]),
                    xmat[:n].reshape(n, 1, *xmat.shape[1:]))
    assert nested.force.shape == (n, 1, len(reader.modules), 3)
    assert np.array_equal(nested.force[:, 0], flat.force[:n])
    data = result.batch.get_data(0)
    mujoco.mj_forward(result.batch.get_model(0), data)  # the probe pose is a per-simulation field
    one = reader.from_data(data)  # a single MjData reads the same
    assert np.allclose(one.force, flat.force[0], atol=1e-6) and np.array_equal(one.active, flat.active[0])
    with pytest.raises(ValueError, match="sensordata"):
        reader(sd[:, :-1], xpos, xmat)
    assert one.force.shape == (len(reader.modules), 3)


def test_unbound_batch_is_refused():
    import mujoco.batch

    m = allegro.build_model(taxel_sites=False)
    b = mujoco.batch.Batch(m, 2, 1)
    with pytest.raises(ValueError, match="bind_batch"):
        SimCoP(m).from_batch(b)


def test_sensed_body_filter():
    """sense=<body>: pads report only that body's contacts."""
    for sensed, expect in (("probe", True), ("decoy", False)):
        spec = probe.probe_spec()
        spec.worldbody.add_body(name="decoy", pos=[0.5, 0.5, 0.5]).add_geom(size=[0.01, 0, 0])
        allegro.set_sensed_body(spec, sensed)
        r = probe.press([("index_middle", 0, 0, 1.0)], spec=spec)
        assert r.row(0)["active"] is expect
        if expect:
            assert r.row(0)["force_err_pct"] < 2.0


@pytest.mark.parametrize("i", [0, 2, 5])  # index tip, a phalanx patch, the thumb tip
def test_jacobian_at_cop_point_matches_finite_differences(result, i):
    """mj_jac at the CoP point (a point fixed on the module's link) vs central differences."""
    module = TARGETS[i][0]
    m = result.batch.get_model(i)
    data = result.batch.get_data(i)
    mujoco.mj_forward(m, data)
    c = SimCoP(m).from_data(data)
    k = SimCoP(m).modules.index(module)
    assert c.active[k]
    point_w = c.point_w[k]
    body = m.body(MODULE_PLACEMENTS[module].link).id
    jacp = np.zeros((3, m.nv))
    mujoco.mj_jac(m, data, jacp, None, point_w, body)
    # the batch's own jac agrees with mj_jac
    bj, _ = result.batch.jac(body, point_w, ids=[i])
    assert np.allclose(bj[0], jacp, atol=1e-12)
    # the point in the link frame, then finite differences over every joint
    R0, x0 = data.xmat[body].reshape(3, 3), data.xpos[body].copy()
    local = R0.T @ (point_w - x0)
    d2 = mujoco.MjData(m)
    h = 1e-6
    fd = np.zeros((3, m.nv))
    for dof in range(m.nv):
        pts = []
        for sgn in (1, -1):
            d2.qpos[:] = data.qpos
            d2.qpos[m.jnt_qposadr[m.dof_jntid[dof]]] += sgn * h
            mujoco.mj_kinematics(m, d2)
            pts.append(d2.xpos[body] + d2.xmat[body].reshape(3, 3) @ local)
        fd[:, dof] = (pts[0] - pts[1]) / (2 * h)
    assert np.abs(jacp - fd).max() < 1e-8  # measured ~1e-11
    finger = module.split("_")[0]
    cols = [m.jnt_dofadr[m.joint(f"{finger}_{j}").id] for j in range(4)]
    assert np.abs(jacp[:, cols]).max() > 0.01  # the finger's joints move the point


def test_taxel_baseline_from_sim_cop(result):
    """cop_to_taxels of the simulated CoP: zero on inactive modules, linear in the force, and the
    pressed module's taxels push inward (Σ f_i · n_i > 0)."""
    xela = pytest.importorskip("copskin.tactile.xela", reason="copskin.tactile.xela (tactile core) not on this branch")
    arrays = xela.allegro_right()
    reader = SimCoP(result.model)
    c = reader.from_batch(result.batch)
    tax = reader.taxels(c, arrays)
    assert set(tax) == set(reader.modules)
    assert sum(t.shape[-2] for t in tax.values()) == 368
    for i, (module, _u, _v, force) in enumerate(TARGETS[:-1]):
        k = reader.modules.index(module)
        t = tax[module][i]
        n = arrays[module].normals
        assert float((t * n).sum()) > 0.1 * force
        for other in reader.modules:
            if other != module:
                assert float(tax[other][i].abs().max()) == 0.0
    import dataclasses

    double = dataclasses.replace(c, force=2 * c.force)
    tax2 = reader.taxels(double, arrays)
    for m in reader.modules:
        assert np.allclose(tax2[m].numpy(), 2 * tax[m].numpy(), atol=1e-12)


def test_back_of_the_tip_is_not_sensed():
    """A press on the back of a curved tip (no taxels there) meets the non-sensing shield: the
    probe is stopped (it rests on the hand) but no module reports it."""
    shield_back = pads.TIP_SHIELD.pos - np.array([0, 0, pads.TIP_SHIELD.size[2]])  # module z = −6.5 mm
    r = probe.press([("index_tip", shield_back + [0, 0.01, 0], np.array([0.0, 0.0, 1.0]), 1.0)])
    assert not r.contact.active[0].any()
    data = r.batch.get_data(0)
    m = r.batch.get_model(0)
    mujoco.mj_forward(m, data)
    names = {m.geom(c.geom[0]).name for c in data.contact} | {m.geom(c.geom[1]).name for c in data.contact}
    assert "shield/index_tip" in names and "probe/tip" in names


def test_shear_full_3d_and_normal_only():
    """A box pushed onto palm_1 with a force tilted 30° from the normal, held by friction (μ = 1): the
    full-3D CoP force equals the applied force (shear included); normal-only keeps cos 30°."""
    spec = allegro.build(gravity=(0, 0, 0), timestep=0.002)
    h = 0.003
    box = spec.worldbody.add_body(name="box", pos=[0.019 + h, -0.021, -0.0204])  # on palm_1's pad
    box.add_freejoint()
    box.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[h, h, h], mass=0.05)
    m = spec.compile()
    d = mujoco.MjData(m)
    c30, s30 = np.cos(np.pi / 6), np.sin(np.pi / 6)
    F = np.array([-c30, s30, 0.0])  # into the palm (−x) and along palm +y = module +x
    d.xfrc_applied[m.body("box").id, :3] = F
    for _ in range(500):
        mujoco.mj_step(m, d)
    mujoco.mj_forward(m, d)
    k = SimCoP(m).modules.index("palm_1")
    full = SimCoP(m, normal_only=False).from_data(d)
    normal = SimCoP(m).from_data(d)
    # MuJoCo's soft friction lets the box creep at a steady few mm/s (no acceleration): the
    # contact then balances the applied force exactly
    assert np.linalg.norm(d.qvel[-6:-3]) < 0.01 and np.abs(d.qacc[-6:]).max() < 1e-3
    assert np.allclose(full.force_w[k], F, atol=0.02)
    assert np.allclose(full.force[k], [s30, 0.0, -c30], atol=0.02)  # sensor frame: shear on x
    assert np.allclose(normal.force[k], [0.0, 0.0, -c30], atol=0.02)
    assert normal.active.sum() == 1


def test_per_simulation_hand_friction_changes_sliding():
    """Hand friction per simulation: a box pushed sideways on palm_1 with a 45° force sticks
    when μ = 1.5 (> tan 45°) and slides away when μ = 0.5 (0.5 s)."""
    import mujoco.batch

    from copskin.robot.dynamics import hand_geom_ids, set_hand_friction

    spec = allegro.build(gravity=(0, 0, 0), timestep=0.002, taxel_sites=False)
    # a flat box (1.5 mm thick, 8 mm square) so that the sideways push cannot tip it over
    box = spec.worldbody.add_body(name="box", pos=[0.019 + 0.0015, -0.021, -0.0204])
    box.add_freejoint()
    box.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.0015, 0.004, 0.004], mass=0.05,
                 friction=[0.1, 0.005, 0.0001])
    m = spec.compile()
    b = mujoco.batch.Batch(m, 2, 1)
    set_hand_friction(b, m, [1.5, 0.5])
    assert np.allclose(b.expanded("geom_friction")[:, hand_geom_ids(m), 0], [[1.5], [0.5]])
    qpos, xfrc = b.bind("qpos"), b.bind("xfrc_applied")
    b.reset()
    xfrc[:, m.body("box").id, :3] = [-0.7071, 0.7071, 0.0]
    b.step(nstep=250)
    adr = m.jnt_qposadr[m.body("box").jntadr[0]]
    moved = qpos[:, adr + 1] - (-0.021)  # along palm +y
    assert moved[0] < 0.002 and moved[1] > 0.02  # measured: 0.5 mm creep vs > 1 m
    with pytest.raises(ValueError, match="sliding"):
        set_hand_friction(b, m, [1.0, 1.0, 1.0])


def test_synthetic_readings_frames_and_no_nan():
    """SimCoP on hand-made sensordata: a known world force/point maps into S by R_Sᵀ; a matched
    contact with zero force (and even a NaN centroid) is inactive and reads exactly 0."""
    m = allegro.build_model(taxel_sites=False)
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    reader = SimCoP(m, normal_only=False)
    sd = np.zeros((2, m.nsensordata))
    k = reader.modules.index("palm_2")
    adr = m.sensor_adr[m.sensor("contact/palm_2").id]
    site = d.site("module/palm_2")
    R = site.xmat.reshape(3, 3)
    p_s = np.array([0.003, -0.002, 0.005])
    sd[0, adr:adr + 7] = [1, -0.2, 0.1, -0.9, *(site.xpos + R @ p_s)]
    sd[1, adr:adr + 7] = [1, 0.0, 0.0, 0.0, np.nan, np.nan, np.nan]
    c = reader(sd, np.broadcast_to(d.site_xpos, (2, m.nsite, 3)), np.broadcast_to(d.site_xmat, (2, m.nsite, 9)))
    assert c.active[0, k] and c.active[0].sum() == 1
    assert np.allclose(c.point[0, k], p_s, atol=1e-12)
    assert np.allclose(c.force[0, k], R.T @ np.array([-0.2, 0.1, -0.9]), atol=1e-12)
    assert not c.active[1].any()
    for f in (c.force, c.point, c.normal, c.force_w, c.point_w):
        assert np.isfinite(f).all()
    assert np.all(c.force[1] == 0) and np.all(c.point[1] == 0)
