"""WarpBackend (MuJoCo Warp on Warp's CPU device) against BatchBackend (C MuJoCo): the same
scene, per-world fields, state and controls agree in qpos, contact-sensor force and CoP over a
short horizon; masked resets, subset steps, divergence and the host mirror behave as the CPU
backend's. Skipped, with the reason, where mujoco_warp is not installed (``copskin[warp]``)."""

import math
import os

import mujoco
import numpy as np
import pytest
import torch

pytest.importorskip("mujoco_warp", reason="MuJoCo Warp not installed: pip install 'copskin[warp]'")

from copskin.sim.backend import BatchBackend, make_backend  # noqa: E402
from copskin.sim.mirror import HostMirror  # noqa: E402
from copskin.sim.warp_backend import WarpBackend  # noqa: E402

torch.set_num_threads(1)

# a pad on a servoed slide pressed by a spinning, sliding ball; a netforce contact sensor
# (ball first: the force acting on the pad, world frame) and a site frame on the pad
XML = """
<mujoco>
  <option timestep="0.002" integrator="implicitfast" cone="elliptic"/>
  <worldbody>
    <body name="pad" pos="0 0 0"><joint name="lift" type="slide" axis="0 0 1" damping="1"/>
      <geom name="padg" type="box" size="0.1 0.1 0.01" mass="0.5"/>
      <site name="padsite" pos="0.01 0 0.01" euler="0 0 30"/></body>
    <body name="ball" pos="0.01 0.005 0.05"><freejoint/><geom name="b" size="0.04" mass="0.2" friction="0.5"/></body>
  </worldbody>
  <actuator><position name="servo" joint="lift" kp="200" kv="5"/></actuator>
  <sensor><contact name="c" body1="ball" body2="pad" reduce="netforce" data="found force pos"/></sensor>
</mujoco>
"""
N = 3
#: the Warp device under test: cpu here; a GPU session runs the same tests with
#: COPSKIN_TEST_WARP_DEVICE=cuda (docs/gpu.md)
DEV = os.environ.get("COPSKIN_TEST_WARP_DEVICE", "cpu")
OUT = ("sensordata", "xpos", "xquat", "site_xpos", "site_xmat")


@pytest.fixture(scope="module")
def model():
    return mujoco.MjModel.from_xml_string(XML)


@pytest.fixture()
def pair(model):
    cb = BatchBackend(model, N, 1, outputs=OUT)
    wb = WarpBackend(model, N, device=DEV, outputs=OUT)
    ball, bg = model.body("ball").id, model.geom("b").id
    for b in (cb, wb):
        b.set_field("body_mass", torch.tensor([0.1, 0.2, 0.4], dtype=torch.float64), index=ball)
        b.set_field("geom_friction", torch.tensor([0.3, 0.6, 1.0]), index=(bg, 0))
        b.set_field("actuator_gainprm", torch.tensor([150.0, 200.0, 300.0]), index=(0, 0))
        b.set_field("actuator_biasprm", -torch.tensor([150.0, 200.0, 300.0]), index=(0, 1))
        b.ctrl[:, 0] = torch.tensor([0.0, 0.01, 0.02])
        b.qvel[:, 1:4] = torch.tensor([0.3, 0.0, 0.0])       # the ball slides along x
        b.qvel[:, 4:7] = torch.tensor([0.0, 0.0, 5.0])       # and spins: quaternions move
        b.forward()
    return cb, wb


def cop(be):
    """Contact force and CoP in the pad site's frame from the netforce sensor: ``(N, 3)`` each."""
    sd, p, R = (np.asarray(be.read(k).cpu(), dtype=np.float64) for k in ("sensordata", "site_xpos", "site_xmat"))
    R = R[:, 0].reshape(-1, 3, 3)
    f = np.einsum("nji,nj->ni", R, sd[:, 1:4])
    c = np.einsum("nji,nj->ni", R, sd[:, 4:7] - p[:, 0])
    return sd[:, 0], f, c


def test_parity_with_batch_backend(pair):
    cb, wb = pair
    assert wb.qpos.dtype == torch.float32 and wb.qpos.shape == cb.qpos.shape
    worst = dict(qpos=0.0, force=0.0, cop=0.0)
    for k in range(20):  # 20 × 5 substeps = 0.2 s
        assert not cb.step(5).any() and not wb.step(5).any()
        worst["qpos"] = max(worst["qpos"], float((cb.qpos - wb.qpos.double().cpu()).abs().max()))
        nc, fc, cc = cop(cb)
        nw, fw, cw = cop(wb)
        np.testing.assert_array_equal(nc, nw)  # one contact each, in every world
        worst["force"] = max(worst["force"], float(np.abs(fc - fw).max() / np.abs(fc).max()))
        worst["cop"] = max(worst["cop"], float(np.abs(cc - cw).max()))
    assert (nc == 1).all() and np.abs(fc[:, 2]).min() > 0.5  # the pad really is pressed
    assert float(cb.qpos[:, 0].std()) > 1e-3                   # and the worlds differ (per-world gains)
    # float32 physics against float64 over 0.2 s of sliding, spinning contact (measured:
    # qpos 8e-7, force 1.2e-4 relative, CoP 1.3e-7 m; before the slide-only invweight fix in
    # WarpBackend.set_const the pad's contact was softer on Warp: force 1.1 %, qpos 2.8e-4)
    assert worst["qpos"] < 2e-5, worst
    assert worst["force"] < 2e-3, worst      # relative to the largest force
    assert worst["cop"] < 1e-5, worst        # m
    # quaternions: same convention (w first) and the spin is seen identically
    q = cb.read("xquat")[:, 2]
    assert float((q[:, 0] - 1).abs().min()) > 1e-2
    assert torch.allclose(q, wb.read("xquat")[:, 2].double().cpu(), atol=1e-3)


def test_views_are_zero_copy(model):
    wb = WarpBackend(model, 2, device=DEV, outputs=("sensordata",))
    wb.qpos[1, 0] = 0.25
    assert float(wb.d.qpos.numpy()[1, 0]) == 0.25
    assert wb.qpos.device == wb.torch_device
    assert wb.qpos.data_ptr() == wb.d.qpos.ptr
    f = wb.field("body_mass")
    assert f.shape == (2, model.nbody) and f.data_ptr() == wb.m.body_mass.ptr


def test_masked_reset_and_subset_step(pair):
    cb, wb = pair
    for b in (cb, wb):
        b.step(10)
    before = wb.qpos.clone()
    wb.reset(torch.tensor([False, True, False]))
    assert torch.equal(wb.qpos[[0, 2]], before[[0, 2]])
    assert torch.allclose(wb.qpos[1].double().cpu(), torch.from_numpy(cb.model.qpos0))
    assert float(wb.ctrl[1, 0]) == 0.0 and float(wb.ctrl[0, 0]) == 0.0
    # a subset step leaves the other worlds exactly where they were
    wb.ctrl[:, 0] = 0.01
    wb.forward()
    snap_q, snap_v, snap_s = wb.qpos.clone(), wb.qvel.clone(), wb.read("sensordata").clone()
    assert not wb.step(5, ids=torch.tensor([1])).any()
    assert torch.equal(wb.qpos[[0, 2]], snap_q[[0, 2]]) and torch.equal(wb.qvel[[0, 2]], snap_v[[0, 2]])
    assert torch.equal(wb.read("sensordata")[[0, 2]], snap_s[[0, 2]])
    assert not torch.equal(wb.qpos[1], snap_q[1])
    # and matches C MuJoCo stepping only that world
    cb.reset(torch.tensor([1]))
    cb.ctrl[:, 0] = 0.01
    cb.forward()
    cb.step(5, ids=torch.tensor([1]))
    assert float((cb.qpos[1] - wb.qpos[1].double().cpu()).abs().max()) < 1e-4


def test_divergence_is_flagged_not_raised(model):
    wb = WarpBackend(model, 4, device=DEV, outputs=("sensordata",), max_qvel=1e3)
    wb.qvel[2, 0] = 1e6
    wb.qvel[1, 5] = float("nan")
    bad = wb.step(2)
    assert bad.device == wb.torch_device and bad.tolist() == [False, True, True, False]
    assert wb.diverged_total == 2
    wb.reset(bad)
    wb.forward()
    assert not wb.step(2).any()
    assert torch.isfinite(wb.qpos).all()


def test_host_mirror_matches_batch(model):
    """make_backend("warp") is what the tasks get: CPU float64 views, the BatchBackend calls."""
    cb = make_backend("batch", model, N, outputs=OUT)
    hm = make_backend("warp", model, N, outputs=OUT, device=DEV)
    assert isinstance(hm, HostMirror) and hm.qpos.dtype == torch.float64 and hm.qpos.device.type == "cpu"
    ball = model.body("ball").id
    for b in (cb, hm):
        b.field("body_mass")[:, ball] = [0.1, 0.2, 0.4]   # a live field write, as the tasks do
        b.set_const()
        b.qpos[:, 1] = torch.tensor([0.05, 0.06, 0.07])  # ball x, written between calls
        b.ctrl[:, 0] = 0.01
        b.forward()
        b.step(10)
    assert float((cb.qpos - hm.qpos).abs().max()) < 1e-4
    assert float((cb.read("sensordata") - hm.read("sensordata")).abs().max()) < 2e-2  # N, ~4 N press
    np.testing.assert_allclose(hm.dev.field("body_mass")[:, ball].cpu().numpy(), [0.1, 0.2, 0.4], rtol=1e-6)
    # copies: the state each way per call, an output only when read after a call
    state = 4 * N * (model.nq + model.nv + model.nu)
    h0, d0 = hm.bytes_h2d, hm.bytes_d2h
    hm.step(1)
    assert (hm.bytes_h2d - h0, hm.bytes_d2h - d0) == (state, state)
    s1 = hm.read("sensordata").clone()
    hm.read("sensordata")
    assert hm.bytes_d2h - d0 == state + 4 * N * model.nsensordata
    assert torch.equal(s1, hm.dev.read("sensordata").double())
    m1, d1 = hm.get_data(2)
    assert abs(m1.body_mass[ball] - 0.4) < 1e-6 and np.allclose(d1.qpos, hm.qpos[2].numpy())


def test_bad_arguments(model):
    wb = WarpBackend(model, 2, device=DEV)
    with pytest.raises(ValueError, match="read name"):
        wb.read("xquat")
    with pytest.raises(ValueError, match="ids"):
        wb.reset(torch.tensor([7]))
    with pytest.raises(ValueError, match="nstep"):
        wb.step(0)
    with pytest.raises(ValueError, match="not a per-world model field"):
        wb.field("geom_contype")
    with pytest.raises(ValueError, match="finite"):
        wb.set_field("body_mass", float("nan"))
    with pytest.raises(ValueError, match="outputs"):
        WarpBackend(model, 1, device=DEV, outputs=("no_such_field",))
    with pytest.raises(ValueError, match="backend"):
        make_backend("physx", model, 1)


def test_missing_cuda_is_one_clear_line(model):
    import warp as wp

    wp.init()
    if wp.is_cuda_available() and torch.cuda.is_available():
        pytest.skip("this machine has CUDA")
    with pytest.raises(RuntimeError, match="CUDA") as exc:
        WarpBackend(model, 1)
    assert "\n" not in str(exc.value)


def test_per_world_mass_updates_the_derived_constants(model):
    """set_const per world: MuJoCo Warp's derived constants (subtree mass, inverse weights,
    actuator acceleration) follow each world's mass as mj_setConst's do."""
    cb = BatchBackend(model, N, 1)
    wb = WarpBackend(model, N, device=DEV)
    pad = model.body("pad").id
    for b in (cb, wb):
        b.set_field("body_mass", torch.tensor([0.25, 0.5, 2.0]), index=pad)
    for name in ("body_subtreemass", "body_invweight0", "dof_invweight0", "actuator_acc0"):
        ref = np.stack([getattr(cb.batch.get_model(i), name) for i in range(N)])
        got = getattr(wb.m, name).numpy().reshape(ref.shape)
        np.testing.assert_allclose(got, ref, rtol=2e-5, atol=1e-6, err_msg=name)
    assert np.ptp(ref[:, 0]) > 0  # the worlds really differ (actuator_acc0 of the pad's servo)


def test_graph_replay_equals_the_plain_loop(model):
    """Substeps replayed from a captured graph (CUDA graph on a GPU; Warp's CPU graph here) give
    what the eager loop gives, including after a field expansion (the graph is recaptured)."""
    wb = WarpBackend(model, N, device=DEV, outputs=OUT, graph=True)
    eager = WarpBackend(model, N, device=DEV, outputs=OUT, graph=False)
    wb.set_field("body_mass", torch.tensor([0.1, 0.2, 0.4]), index=model.body("ball").id)
    wb.ctrl[:, 0] = torch.tensor([0.0, 0.01, 0.02])
    wb.qvel[:, 1] = 0.3
    for b in (wb, eager):
        b.qpos.copy_(wb.qpos)
        b.qvel.copy_(wb.qvel)
        b.ctrl.copy_(wb.ctrl)
        for name in wb._fields:
            b.field(name).copy_(wb.field(name))
        b.set_const()
        b.forward()
    for _ in range(4):
        wb.step(5)
        eager.step(5)
    assert wb.graph and not eager.graph and 5 in wb._graphs
    assert float(wb.read("sensordata")[:, 3].abs().min()) > 0.5  # in contact: a real solve is replayed
    assert torch.equal(wb.qpos, eager.qpos) and torch.equal(wb.read("sensordata"), eager.read("sensordata"))
    wb.set_field("dof_damping", 2.0)   # a new expanded field: the graph must be recaptured
    eager.set_field("dof_damping", 2.0)
    assert not wb._graphs
    wb.step(5)
    eager.step(5)
    assert 5 in wb._graphs and torch.equal(wb.qpos, eager.qpos)
    # a subset step around the graph: the others untouched, the stepped world as eager
    before = wb.qpos.clone()
    wb.step(5, ids=torch.tensor([0]))
    eager.step(5, ids=torch.tensor([0]))
    assert torch.equal(wb.qpos[1:], before[1:]) and torch.equal(wb.qpos, eager.qpos)


# a ball dropped on a board fixed to the world through two fixed bodies (no joint: MuJoCo Warp
# places such geoms once, in make_data, and WarpBackend must move them when their pose is per world)
STATIC_XML = """
<mujoco>
  <option timestep="0.002"/>
  <worldbody>
    <body name="stand" pos="0 0 0"><body name="shelf" pos="0 0 0.1">
      <geom name="board" type="box" size="0.2 0.2 0.01" friction="0.8"/></body></body>
    <body name="ball" pos="0 0 0.2"><freejoint/><geom name="b" size="0.03" mass="0.1"/></body>
  </worldbody>
  <sensor><contact name="c" body1="ball" body2="shelf" reduce="netforce" data="found force pos"/></sensor>
</mujoco>
"""


def test_fixed_bodies_per_world_poses_move_their_geoms():
    """Per-world body_pos/body_quat of fixed bodies (a chain of two under the world) and geom_pos
    of a fixed geom move its collision geometry on Warp as on C MuJoCo: the ball lands on each
    world's board (different heights, a tilt that rolls it, a board shifted sideways). Fails
    without WarpBackend._place_static_geoms (every world's ball lands on the compiled board)."""
    m = mujoco.MjModel.from_xml_string(STATIC_XML)
    out = ("sensordata", "geom_xpos")
    cb = BatchBackend(m, N, 1, outputs=out)
    wb = WarpBackend(m, N, device=DEV, outputs=out)
    stand, shelf, board = m.body("stand").id, m.body("shelf").id, m.geom("board").id
    tilt = 0.15
    for b in (cb, wb):
        b.set_field("body_pos", torch.tensor([[0.0, 0.0, 0.0], [0.0, 0.0, 0.03], [0.01, 0.0, -0.04]]), index=stand)
        b.set_field("body_quat", torch.tensor([[1.0, 0, 0, 0], [math.cos(tilt / 2), math.sin(tilt / 2), 0, 0],
                                               [1.0, 0, 0, 0]]), index=shelf)
        b.set_field("geom_pos", torch.tensor([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.05, 0.0, 0.0]]), index=board,
                    set_const=False)
        b.set_const()  # C MuJoCo 4 takes a fixed geom's new geom_pos only through mj_setConst
        b.forward()
    np.testing.assert_allclose(wb.read("geom_xpos")[:, board].double().cpu().numpy(),
                               cb.read("geom_xpos")[:, board].numpy(), atol=1e-6)
    worst = 0.0
    for _ in range(40):  # 0.4 s: falls 3-14 cm, lands, rolls on the tilted board
        assert not cb.step(5).any() and not wb.step(5).any()
        worst = max(worst, float((cb.qpos - wb.qpos.double().cpu()).abs().max()))
    z = cb.qpos[:, 2]
    assert float(z.max() - z.min()) > 0.05 and (cb.read("sensordata")[:, 0] > 0).all()  # each on its own board
    assert abs(float(cb.qvel[1, 1])) > 0.05                                              # rolling down the tilt
    assert worst < 2e-5, worst  # m (measured: 4.7e-7)
