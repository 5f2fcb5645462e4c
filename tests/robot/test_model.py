"""Names, sensors, pads and taxel sites of the generated hand model."""

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from copskin.robot import allegro, pads  # noqa: E402
from copskin.robot.hand_data import JOINT_NAMES, MODULE_PLACEMENTS  # noqa: E402
from copskin.sim.probe import HOLD_POSE  # noqa: E402


def _xela():
    return pytest.importorskip("copskin.tactile.xela",
                               reason="copskin.tactile.xela (the tactile core's module geometry) is not on "
                                      "this branch yet; taxel sites are added only when it is")


@pytest.fixture(scope="module")
def model():
    return allegro.build_model()


def _pose(model, q):
    data = mujoco.MjData(model)
    for j, v in zip(JOINT_NAMES, q):
        data.qpos[model.jnt_qposadr[model.joint(j).id]] = v
    mujoco.mj_forward(model, data)
    return data


def test_names_and_sensors(model):
    names = allegro.module_names()
    assert len(names) == 18 and len(set(names)) == 18
    assert model.nu == 16 and model.njnt == 16
    for j in JOINT_NAMES:
        assert model.actuator(j).trnid[0] == model.joint(j).id
    for m in names:
        s = model.sensor(f"contact/{m}")
        assert s.type[0] == mujoco.mjtSensor.mjSENS_CONTACT
        assert s.dim[0] == allegro.CONTACT_DIM
        assert s.refid[0] == model.body(f"pad/{m}").id  # slot 2 is the pad
        assert model.site(f"module/{m}").bodyid[0] == model.body(f"pad/{m}").id
        for g in allegro.pad_geom_names(m):
            assert model.geom(g).bodyid[0] == model.body(f"pad/{m}").id
        link = MODULE_PLACEMENTS[m].link
        assert model.body_parentid[model.body(f"pad/{m}").id] == model.body(link).id
    assert model.nsensordata == 18 * 7


def test_sensor_subset_and_bad_names():
    m = allegro.build_model(modules=["index_tip", "thumb_tip"], taxel_sites=False)
    assert m.nsensor == 2 and m.nsensordata == 14
    with pytest.raises(ValueError, match="modules"):
        allegro.build(modules=["index_nail"])
    with pytest.raises(ValueError, match="timestep"):
        allegro.build(timestep=0.0)


def test_self_collision_option():
    quiet = allegro.build_model(taxel_sites=False)
    selfc = allegro.build_model(taxel_sites=False, self_collision=True)
    curl = np.array([0, 1.2, 1.2, 1.0] * 3 + [1.2, 1.0, 1.0, 1.0])  # fingers closed on the thumb
    for q, expect_selfc in ((np.zeros(16), 0), (HOLD_POSE, 0), (curl, None)):
        assert _pose(quiet, q).ncon == 0
        n = _pose(selfc, q).ncon
        assert n > 0 if expect_selfc is None else n == expect_selfc


def test_pads_are_outermost_on_their_links(model):
    """The sensing surface of every pad lies outside every non-pad geom of the hand, so a touch
    on the taxel area meets the pad first (points 0.3 mm above the surface are in no link box)."""
    data = _pose(model, HOLD_POSE)
    boxes = [g for g in range(model.ngeom) if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX
             and not model.geom(g).name.startswith("pad/")]
    for m in allegro.module_names():
        kind = MODULE_PLACEMENTS[m].kind
        site = data.site(f"module/{m}")
        R = site.xmat.reshape(3, 3)
        from copskin.sim.probe import pad_point

        for u, v in ((0, 0), (0.8, 0.8), (-0.8, 0.5)) if kind != "tip" else ((0, 0), (0.5, 0.3), (-0.8, 0.1)):
            p_s, n_s = pad_point(m, u, v)
            p_w = site.xpos + R @ (p_s - 3e-4 * n_s)
            for g in boxes:
                local = data.geom_xmat[g].reshape(3, 3).T @ (p_w - data.geom_xpos[g])
                assert np.any(np.abs(local) > model.geom_size[g]), (m, model.geom(g).name)


def test_taxel_sites_coincide_with_tactile_geometry(model):
    xela = _xela()
    arrays = xela.allegro_right()
    assert set(arrays) == set(allegro.module_names())
    n = sum(1 for i in range(model.nsite) if model.site(i).name.startswith("taxel/"))
    assert n == 368
    rng = np.random.default_rng(0)
    lo = np.array([model.jnt_range[model.joint(j).id, 0] for j in JOINT_NAMES])
    hi = np.array([model.jnt_range[model.joint(j).id, 1] for j in JOINT_NAMES])
    for q in (np.zeros(16), rng.uniform(lo, hi)):
        data = _pose(model, q)
        worst = 0.0
        for name, arr in arrays.items():
            site = data.site(f"module/{name}")
            R, o = site.xmat.reshape(3, 3), site.xpos
            for k in range(arr.num_taxels):
                t = data.site(f"taxel/{name}/{k}")
                worst = max(worst, np.linalg.norm(t.xpos - (o + R @ arr.positions_np[k])))
                assert np.abs(t.xmat.reshape(3, 3) - R @ arr.rotations_np[k]).max() < 1e-9
        assert worst < 1e-9


def test_pads_coincide_with_taxel_surfaces():
    """Taxels lie on their pad's sensing surface (flat: exactly; curved tip: ≤ 0.3 mm) and the
    pad normals agree with the tactile core's taxel normals (≤ 1°)."""
    xela = _xela()
    for name, arr in xela.allegro_right().items():
        kind = MODULE_PLACEMENTS[name].kind
        d = pads.pad_distance(kind, arr.positions_np)
        assert d.max() < (1e-9 if kind != "tip" else 3e-4), name
        n = pads.pad_normals(kind, arr.positions_np)
        cos = np.clip((n * arr.normals_np).sum(-1), -1, 1)
        assert np.degrees(np.arccos(cos)).max() < 1.0, name


def test_tip_pad_uses_the_tactile_core_surface_fit():
    _xela()
    from copskin.tactile import xela_tip

    a, c, z0, y0, b = xela_tip.TIP_SURFACE
    f = pads.TIP_FIT
    assert (f["a"], f["b"], f["c"], f["z0"], f["y0"]) == pytest.approx((a, b, c, z0, y0), abs=1e-6)


def test_hand_config_yaml_round_trip():
    import yaml

    from copskin.robot.dynamics import HandDynamics

    cfg = allegro.HandConfig(sense="ball", timestep=0.004, dynamics=HandDynamics(kp=3.0, kv=0.1),
                             modules=["index_tip", "palm_1"])
    back = allegro.HandConfig.from_dict(yaml.safe_load(yaml.safe_dump(cfg.to_dict())))
    assert back.to_dict() == cfg.to_dict()
    spec = allegro.build(back, taxel_sites=False)
    with pytest.raises(ValueError, match="ball"):  # the sensed body must exist when compiling
        allegro.compile_model(spec)
    spec.worldbody.add_body(name="ball", pos=[0.1, 0, 0.1]).add_geom(size=[0.02, 0, 0])
    m = allegro.compile_model(spec)
    assert m.opt.timestep == 0.004 and m.nsensor == 2
    assert m.actuator_gainprm[0, 0] == 3.0
    assert m.sensor_objtype[0] == mujoco.mjtObj.mjOBJ_XBODY  # sense="ball": slot 1 is that subtree
    assert m.sensor_objid[0] == m.body("ball").id
    with pytest.raises(ValueError, match="unknown"):
        allegro.HandConfig.from_dict({"stiffness": 1})


def test_module_names_and_ids_match_the_tactile_core():
    xela = _xela()
    assert allegro.module_names() == xela.module_names()
    arrays = xela.allegro_right()
    for m in allegro.module_names():
        assert MODULE_PLACEMENTS[m].module_id == arrays[m].module_id
        kind = {"uSPa44": "patch4x4", "uSPa46": "palm4x6", "uSCuAH": "tip"}[arrays[m].model]
        assert MODULE_PLACEMENTS[m].kind == kind
