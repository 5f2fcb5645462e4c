"""Sysid that knows how well it can do (issue 16, item 4): the Cramér-Rao bound of a probe
plan (``identify.parameter_std``), the default plan's accuracy on the 12 index-finger
parameters, and the delay scan on two joints."""

import numpy as np
import pytest

from copskin.sysid.identify import fit, fit_with_delay, parameter_std
from copskin.sysid.probes import DEFAULT_KINDS, ProbeConfig, make_plan
from copskin.sysid.simulate import hidden_dynamics, simulate_recording

from .conftest import SHORT


def test_parameter_std_scales_with_noise_and_data(tiny_recording, hidden):
    """The bound is σ (JᵀJ)^-½: proportional to the noise; the measured errors of the tiny fit
    (1 mrad) sit within a few bounds of the truth."""
    s1 = parameter_std(tiny_recording, hidden, joints=["index_1"], noise=1e-3, threads=2)
    s2 = parameter_std(tiny_recording, hidden, joints=["index_1"], noise=2e-3, threads=2)
    assert s1.shape == (1, 3) and np.all(s1 > 0) and np.all(s1 < 0.05)
    np.testing.assert_allclose(s2, 2 * s1, rtol=1e-9)
    res = fit(tiny_recording, method="lsq", budget=60, threads=2)
    err = np.abs(np.log(res.values() / res.space.values(hidden)))
    assert np.all(err < 4 * s1), (err, s1)
    with pytest.raises(ValueError, match="samples"):
        fit(tiny_recording, budget=5, samples="some")


def test_default_plan_repeats_step_and_chirp():
    cfg = ProbeConfig()
    assert tuple(cfg.kinds) == DEFAULT_KINDS == ("step", "ramp", "chirp", "step", "chirp")
    plan = make_plan(joints="index_3")
    assert [s.kind for s in plan.segments] == list(DEFAULT_KINDS)


def test_delay_scan_on_two_joints(hidden):
    """Two joints of the index finger, each a step and a ramp, a hidden 10 ms command delay: the
    scan over 5/10/15 ms finds it and the six parameters come out close to the truth."""
    plan = make_plan(joints="index_1,index_2", kinds=("step", "ramp"), kp=3.0, kv=0.1, **SHORT)
    late = simulate_recording(plan, hidden, noise=1e-3, seed=5, command_delay=0.010)
    res = fit_with_delay(late, method="lsq", budget=60, threads=2, delays=[0.005, 0.010, 0.015])
    assert res.config.command_delay == pytest.approx(0.010)
    costs = dict(res.delay_scan)
    assert costs[0.010] < 0.8 * min(costs[0.005], costs[0.015])
    err = 100 * np.abs(res.values() / res.space.values(hidden) - 1)
    assert res.space.joints == ("index_1", "index_2")
    assert err[:, :2].max() < 3 and err[:, 2].max() < 10, err
    assert not res.rejections()


@pytest.mark.slow
def test_default_plan_identifies_index_finger_within_2_percent():
    """The default plan (52 s), a hidden draw not used to choose it (7) and a noise draw (2):
    all 12 parameters within 2 % (measured 1.65 %, index_0 friction; docs/sysid.md §4)."""
    truth = hidden_dynamics(3.0, 0.1, seed=7)
    rec = simulate_recording(make_plan(joints="index", kp=3.0, kv=0.1), truth, noise=1e-3, seed=2)
    res = fit(rec, method="lsq", threads=2)
    err = 100 * np.abs(res.values() / res.space.values(truth) - 1)
    assert err.max() < 2, err
    assert res.rms_after_mrad < 1.05 * res.noise_mrad
