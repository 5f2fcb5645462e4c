import numpy as np
import pytest

from copskin.sysid.identify import FitConfig, fit


def test_least_squares_recovers_hidden_parameters(lsq_fit, hidden):
    """Index finger, hidden parameters different per joint, 1 mrad noise: stiffness and
    damping within 2 %, friction within 10 % (the issue's check). Measured on the default
    plan over noise draws 2–5, the worst damping error is 1.5–2.8 %: this bound is at the
    edge of what 1 mrad noise allows (docs/benchmarks.md). ``lsq_fit``: fit(noisy_recording,
    method="lsq", budget=200, threads=2), shared with the demo stage's test."""
    res = lsq_fit
    err = 100 * np.abs(res.values() / res.space.values(hidden) - 1)
    assert res.space.joints == ("index_0", "index_1", "index_2", "index_3")
    assert err[:, 0].max() < 2 and err[:, 1].max() < 2, err
    assert err[:, 2].max() < 10, err
    # the fit explains the data down to the noise (1 mrad), from many times that
    assert res.rms_before_mrad > 3 and res.rms_after_mrad < 1.05
    assert res.rollouts <= 200


@pytest.mark.parametrize("method, budget, mode", [("lsq", 40, "all"), ("cmaes", 30, "all"), ("bo", 16, "all"),
                                                  ("lsq", 40, "joint")])
def test_every_method_lowers_the_objective(tiny_recording, method, budget, mode):
    res = fit(tiny_recording, method=method, budget=budget, mode=mode, threads=2)
    assert res.cost_after < 0.8 * res.cost_before, (res.cost_before, res.cost_after)
    assert res.rollouts <= budget + 2
    best = [h[2] for h in res.history]
    assert all(b1 <= b0 for b0, b1 in zip(best[:-1], best[1:]))  # running best never rises


@pytest.mark.parametrize("method", ["cmaes", "bo", "lsq"])
def test_reproducible_from_the_seed(tiny_recording, method):
    budget = {"cmaes": 20, "bo": 12, "lsq": 20}[method]
    a = fit(tiny_recording, method=method, budget=budget, seed=5, threads=2)
    b = fit(tiny_recording, method=method, budget=budget, seed=5, threads=2)
    c = fit(tiny_recording, method=method, budget=budget, seed=6, threads=2)
    assert np.array_equal(a.values(), b.values()) and a.cost_after == b.cost_after
    # the stochastic methods follow their seed; least squares does not depend on it
    assert np.array_equal(a.values(), c.values()) == (method == "lsq")


def test_fit_rejects_bad_settings(tiny_recording, short_plan):
    from copskin.sysid.recording import SysidRecording

    with pytest.raises(ValueError, match="method"):
        fit(tiny_recording, method="newton")
    with pytest.raises(ValueError, match="index_0 is not probed"):
        fit(tiny_recording, joints="index_0", budget=2)
    with pytest.raises(ValueError, match="parameters"):
        fit(tiny_recording, parameters=("stiffness",), budget=2)
    with pytest.raises(ValueError, match="plan"):
        fit(SysidRecording.from_plan(short_plan))
    with pytest.raises(ValueError, match="FitConfig"):
        FitConfig.from_dict({"methd": "lsq"})


def _armature_case(plan, hidden, budget=300):
    from dataclasses import replace

    from copskin.sysid.simulate import simulate_recording

    rng = np.random.default_rng(7)
    true = replace(hidden, armature=0.001 * np.exp(rng.uniform(np.log(0.5), np.log(2.0), 16)))
    rec = simulate_recording(plan, true, noise=1e-3, seed=4)
    res = fit(rec, method="lsq", budget=budget, parameters=("kp", "kv", "frictionloss", "armature"), threads=2)
    return 100 * np.abs(res.values() / res.space.values(true) - 1)


def test_least_squares_with_armature_short(short_plan, hidden):
    """Optional armature (hidden ×0.5–2 per joint) is identified with the other three; the
    short plan excites the distal joint less (measured worst 5.3 %). Budget 130: the fit has
    converged by then (105 rollouts, worst 5.35 %, as with budget 300 and 243 rollouts; 60
    rollouts leave 20 %)."""
    err = _armature_case(short_plan, hidden, budget=130)
    assert err.max() < 10, err


@pytest.mark.slow
def test_least_squares_with_armature_default_plan(hidden):
    from copskin.sysid.probes import make_plan

    err = _armature_case(make_plan(joints="index", kp=3.0, kv=0.1), hidden)
    assert err.max() < 5, err  # measured worst 2.7 % (index_0 damping and friction)
