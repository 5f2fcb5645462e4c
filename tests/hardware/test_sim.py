"""The MuJoCo-backed emulator: one simulation serves the XELA stream and the emulated hand."""

import math
import time

import numpy as np
import pytest

pytest.importorskip("mujoco")

from copskin.hardware.sim import SimForces, SimHand, probe_scene  # noqa: E402
from copskin.hardware.sources import ResponseSource  # noqa: E402
from copskin.tactile import xela  # noqa: E402


class FakeClock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def test_touch_follows_motion_in_one_simulation(layout):
    clock = FakeClock()
    sim = probe_scene("index_tip", force=1.0, clock=clock, max_lag=1.0)
    forces, hand = SimForces(sim), SimHand(sim)
    clock.t = 0.6  # the probe settles on the pad
    f = forces.forces(0, 0.0)
    assert sim.steps == round(0.6 / sim.dt)
    c = forces.last_contact
    k = forces.reader.modules.index("index_tip")
    assert [m for m, a in zip(forces.reader.modules, c.active) if a] == ["index_tip"]
    assert float(np.linalg.norm(c.force_w[k])) == pytest.approx(1.0, rel=1e-3)  # the probe's 1 N
    tip = layout.slice("index_tip")
    expect = forces.reader.taxels(c)["index_tip"].numpy()
    np.testing.assert_array_equal(f[tip], expect)
    assert np.abs(np.delete(f, np.r_[tip], 0)).max() == 0  # nothing else is touched
    # a press: the taxel nearest the contact point carries the largest load, along its normal
    arr = xela.allegro_right()["index_tip"]
    near = int(np.argmin(np.linalg.norm(arr.positions_np - c.point[k], axis=-1)))
    load = (f[tip] * arr.normals_np).sum(-1)
    assert int(np.argmax(load)) == near and load[near] > 0.1
    # the hand abducts the index finger 0.4 rad: the same simulation loses the contact
    q = hand.read().q
    target = q.copy()
    target[0] += 0.4
    hand.command(target)
    clock.t = 1.6
    f2 = forces.forces(1, 0.0)
    assert not forces.last_contact.active.any() and np.abs(f2).max() == 0
    assert abs(hand.read().q[0] - target[0]) < 1e-3


def test_lag_is_dropped_not_accumulated():
    clock = FakeClock()
    sim = probe_scene(force=0.0, clock=clock, max_lag=0.05)
    clock.t = 10.0
    n = sim.advance()
    assert n == round(0.05 / sim.dt) and sim.dropped_steps == round(10.0 / sim.dt) - n
    clock.t = 10.01
    assert sim.advance() == 5  # back to real time: 10 ms of 2 ms steps


def test_simulated_stream_over_loopback(skin, servers, clients, layout):
    """XELA frames from the simulation decode to the simulated taxel forces, and a hand
    command issued afterwards shows up in the following frames."""
    sim = probe_scene("index_tip", force=1.0)
    forces, hand = SimForces(sim), SimHand(sim)
    emu = servers(ResponseSource(forces, skin), rate=100.0)
    cl = clients(emu.url, calibration=skin.truth, tare_on_connect=False)
    tip = layout.slice("index_tip")
    bound = math.sqrt(3) * 0.5 / skin.truth.gain.min()

    def settled(_):
        f = cl.latest()
        return f is not None and sim.sim_time > 0.5 and np.abs(f.forces[tip]).max() > 0.1
    assert cl.wait_for(settled, 10.0)
    time.sleep(0.1)
    f = cl.latest()
    expect = forces.reader.taxels(forces.last_contact)["index_tip"].numpy()
    assert np.abs(f.forces[tip] - expect).max() < bound + 2e-3  # quantisation + 10 ms of settling
    target = hand.read().q
    target[0] += 0.4
    hand.command(target)
    assert cl.wait_for(lambda _: np.abs(cl.latest().forces[tip]).max() <= bound, 10.0)
