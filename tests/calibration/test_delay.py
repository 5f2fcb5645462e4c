import numpy as np
import pytest

from copskin.calibration.delay import estimate_delay, resample_uniform


def _events(seed, dt=0.01, T=30.0):
    rng = np.random.default_rng(seed)
    t = np.arange(0, T, dt)
    ev = np.zeros_like(t)
    for c, a in zip(rng.uniform(1, T - 1, 25), rng.uniform(0.5, 2, 25)):
        ev += a * np.exp(-0.5 * ((t - c) / 0.08) ** 2)
    return t, ev, rng


@pytest.mark.parametrize("delay", [0.0, 0.0137, 0.0437, 0.1234])
def test_delay_within_5ms_with_noise(delay):
    t, ev, rng = _events(int(delay * 1e4))
    a = ev + 0.03 * rng.standard_normal(len(t))
    b = 0.6 * np.interp(t - delay, t, ev) + 0.2 + 0.03 * rng.standard_normal(len(t))
    est = estimate_delay(a, b, 0.01)
    assert abs(est.delay - delay) < 0.005, est
    # sign: the reference lagging gives a negative delay
    assert abs(estimate_delay(b, a, 0.01).delay + delay) < 0.005


def test_bad_input():
    with pytest.raises(ValueError, match="constant"):
        estimate_delay(np.ones(100), np.arange(100.0), 0.01)
    with pytest.raises(ValueError, match="same shape"):
        estimate_delay(np.ones(10), np.ones(11), 0.01)
    with pytest.raises(ValueError, match="NaN"):
        estimate_delay(np.r_[np.nan, np.arange(20.0)], np.arange(21.0), 0.01)
    with pytest.raises(ValueError, match="increasing"):
        resample_uniform([0, 1, 1, 2], [0, 1, 2, 3])
