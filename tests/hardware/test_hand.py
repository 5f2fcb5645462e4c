"""The hand interface's safety layer: limits, rate, torque caps, watchdog; and IdealHand."""

import time

import numpy as np
import pytest

from copskin.hardware.hand import (JOINT_LOWER, JOINT_UPPER, TORQUE_CAPS, Hand, IdealHand, SafetyConfig,
                                   SafetyLayer)
from copskin.hardware.recorder import JOINT_NAMES


def test_defaults_follow_the_hardware_facts():
    assert JOINT_NAMES[12] == "thumb_0" and JOINT_LOWER[12] == 0.263 and JOINT_UPPER[13] == 1.163
    assert JOINT_LOWER[0] == -0.47 and JOINT_UPPER[9] == 1.61 and TORQUE_CAPS[1] == 0.56
    assert TORQUE_CAPS[12] == 0.44 and TORQUE_CAPS[15] == 0.23


def test_each_limit_in_turn():
    cfg = SafetyConfig(max_step=0.05, kp=3.0)
    s = SafetyLayer(cfg)
    q = np.clip(np.zeros(16), JOINT_LOWER, JOINT_UPPER)
    s.reset(q)
    # within every limit: passes unchanged
    small = q + 0.01
    out, held = s.filter(small, q, joint_age=0.0)
    np.testing.assert_array_equal(out, small)
    assert not held
    # a 1 rad jump moves by max_step only
    out, _ = s.filter(small + 1.0, small, joint_age=0.0)
    np.testing.assert_allclose(out, np.minimum(small + 0.05, JOINT_UPPER))
    # torque cap: with the joints lagging 0.2 rad behind, kp (target − q) ≤ cap
    lag = out - 0.2
    out2, _ = s.filter(out + 0.05, lag, joint_age=0.0)
    assert np.all(np.abs(3.0 * (out2 - lag)) <= TORQUE_CAPS + 1e-12)
    np.testing.assert_allclose(out2, np.minimum(out + 0.05, lag + TORQUE_CAPS / 3.0))
    # the joint limits win: a target beyond them stops at the limit
    s.reset(JOINT_UPPER - 0.01)
    out3, _ = s.filter(JOINT_UPPER + 5, JOINT_UPPER - 0.01, joint_age=0.0)
    np.testing.assert_allclose(out3, JOINT_UPPER)
    # 3 abduction joints (limit 0.47 rad) also hit their limit during the 1 rad jump
    assert s.counters["limited"] == 3 + 16 and s.counters["rate_limited"] >= 16 and s.counters["torque_limited"] > 0


def test_watchdog_holds_and_recovers():
    s = SafetyLayer(SafetyConfig(max_age=0.1))
    q = np.clip(np.full(16, 0.3), JOINT_LOWER, JOINT_UPPER)
    first, _ = s.filter(q + 0.02, q, joint_age=0.0)
    for ages in ((0.5, 0.0), (0.0, 0.2), (np.inf, np.nan)):
        out, held = s.filter(q + 0.04, q, *ages)
        assert held
        np.testing.assert_array_equal(out, first)  # the previous target, exactly
    out, held = s.filter(np.full(16, np.nan), q, 0.0, 0.0)
    assert held and s.counters["invalid"] == 1 and s.counters["holds"] == 4
    out, held = s.filter(q + 0.04, q, 0.0, 0.0)
    assert not held
    np.testing.assert_allclose(out, np.clip(q + 0.04, JOINT_LOWER, JOINT_UPPER))


def test_bad_config_named():
    with pytest.raises(ValueError, match="max_step"):
        SafetyConfig(max_step=0)
    with pytest.raises(ValueError, match="lower"):
        SafetyConfig(lower=np.zeros(15))
    with pytest.raises(ValueError, match="max_age"):
        SafetyConfig(max_age=-1)
    with pytest.raises(ValueError, match="q_target"):
        SafetyLayer().filter(np.zeros(3), np.zeros(16), 0.0)


def test_ideal_hand_tracks_its_target():
    h = IdealHand(kp=3.0, tau_s=0.02)
    assert isinstance(h, Hand)
    target = np.clip(np.full(16, 0.5), JOINT_LOWER, JOINT_UPPER)
    h.command(target)
    s0 = h.read()
    np.testing.assert_allclose(s0.tau, 3.0 * (target - s0.q))
    time.sleep(0.2)  # ten time constants
    s1 = h.read()
    assert np.abs(s1.q - target).max() < 1e-3 * np.abs(target).max() + 1e-4
