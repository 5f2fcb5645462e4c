"""BatchBackend: zero-copy views, analytic motion, subset resets, per-simulation fields,
divergence handling."""

import mujoco
import numpy as np
import pytest
import torch

from copskin.sim.backend import BatchBackend

torch.set_num_threads(1)

XML = """
<mujoco>
  <option timestep="0.002" integrator="implicitfast"/>
  <worldbody>
    <body name="ball" pos="0 0 1"><freejoint/><geom size="0.05" mass="0.2"/></body>
    <body name="cart" pos="0 1 0"><joint name="slide" type="slide" axis="1 0 0"/>
      <geom type="box" size="0.05 0.05 0.05" mass="1.0" contype="0" conaffinity="0"/></body>
  </worldbody>
  <actuator><motor name="push" joint="slide" gear="1"/></actuator>
  <sensor><framepos objtype="body" objname="ball"/></sensor>
</mujoco>
"""


@pytest.fixture()
def be():
    m = mujoco.MjModel.from_xml_string(XML)
    return BatchBackend(m, 4, 1, outputs=("xpos", "sensordata"))


def test_views_are_zero_copy(be):
    be.qpos[2, 0] = 0.5
    assert be.batch.bind("qpos")[2, 0] == 0.5
    assert be.qpos.data_ptr() == be.batch.bind("qpos").__array_interface__["data"][0]


def test_free_fall_is_analytic_and_outputs_current(be):
    n = 50
    be.step(n)
    t = n * be.model.opt.timestep
    g = 9.81
    z = be.qpos[:, 2]
    # semi-implicit Euler: z = z0 - g dt^2 n(n+1)/2, exact fall g t^2/2 within g dt t
    dt = be.model.opt.timestep
    assert torch.allclose(z, torch.full_like(z, 1.0 - g * dt * dt * n * (n + 1) / 2), atol=1e-9)
    assert abs(float(z[0]) - (1.0 - 0.5 * g * t * t)) < g * dt * t
    # forward stages ran at the new state: the body position and the sensor agree with qpos
    ball = be.model.body("ball").id
    assert torch.allclose(be.read("xpos")[:, ball, :], be.qpos[:, :3], atol=1e-12)
    assert torch.allclose(be.read("sensordata")[:, :3], be.qpos[:, :3], atol=1e-12)


def test_reset_touches_only_given_ids(be):
    be.step(20)
    before = be.qpos.clone()
    be.reset(torch.tensor([1, 3]))
    be.forward(torch.tensor([1, 3]))
    assert torch.equal(be.qpos[[0, 2]], before[[0, 2]])
    assert torch.allclose(be.qpos[[1, 3], 2], torch.ones(2, dtype=torch.float64))
    mask = torch.tensor([True, False, False, False])
    be.reset(mask)
    assert float(be.qpos[0, 2]) == 1.0 and torch.equal(be.qpos[2], before[2])


def test_per_simulation_mass_sets_acceleration(be):
    cart = be.model.body("cart").id
    masses = torch.tensor([0.5, 1.0, 2.0, 4.0], dtype=torch.float64)
    be.set_field("body_mass", masses, index=cart)
    np.testing.assert_allclose(be.batch.expanded("body_mass")[:, cart], masses.numpy())
    be.ctrl[:, 0] = 1.0  # 1 N on the slide
    be.step(1)
    dof = be.model.jnt_dofadr[be.model.joint("slide").id]
    acc = be.qvel[:, dof] / be.model.opt.timestep
    np.testing.assert_allclose(acc.numpy(), (1.0 / masses).numpy(), rtol=1e-9)
    # a subset write leaves the other rows alone
    be.set_field("body_mass", 3.0, ids=torch.tensor([0]), index=cart)
    np.testing.assert_allclose(be.batch.expanded("body_mass")[:, cart], [3.0, 1.0, 2.0, 4.0])


def test_divergence_is_flagged_not_raised(be):
    be.qvel[2, 0] = 1e30
    be.qvel[1, 5] = np.nan
    bad = be.step(5)
    assert bad.tolist() == [False, True, True, False]
    assert be.diverged_total == 2
    be.reset(bad)
    be.forward(bad)
    assert not be.step(5).any()
    assert torch.isfinite(be.qpos).all()


def test_bad_arguments(be):
    with pytest.raises(ValueError, match="read name"):
        be.read("xquat")
    with pytest.raises(ValueError, match="ids"):
        be.reset(torch.tensor([7]))
    with pytest.raises(ValueError, match="nstep"):
        be.step(0)
    with pytest.raises(ValueError, match="not a per-simulation model field"):
        be.field("no_such_field")
    with pytest.raises(ValueError, match="finite"):
        be.set_field("body_mass", np.nan)


def test_step_subset(be):
    before = be.qpos.clone()
    be.qvel[0, 0] = 1e30  # diverging, but not stepped: not flagged
    bad = be.step(10, ids=torch.tensor([1, 2]))
    assert not bad.any()
    assert torch.equal(be.qpos[[0, 3]], before[[0, 3]])
    assert float(be.qpos[1, 2]) < 1.0 and float(be.qpos[2, 2]) < 1.0
