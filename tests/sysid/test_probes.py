import numpy as np
import pytest

from copskin.robot.hand_data import JOINT_LIMITS, JOINT_NAMES
from copskin.sysid.probes import ProbeConfig, make_plan, resolve_joints, rest_pose


def _limits():
    lo = np.array([JOINT_LIMITS[j][0] for j in JOINT_NAMES])
    hi = np.array([JOINT_LIMITS[j][1] for j in JOINT_NAMES])
    return lo, hi


@pytest.mark.parametrize("over", [{}, {"parallel_fingers": False}, {"step_amplitude": 3.0, "ramp_amplitude": 3.0,
                                                                      "chirp_amplitude": 3.0},
                                  {"rest": [l + 0.06 for l in _limits()[0]], "margin": 0.05}])
def test_plan_inside_joint_limits(over):
    margin = over.get("margin", 0.05)
    plan = make_plan(**over)
    lo, hi = _limits()
    assert np.all(plan.q_target >= lo + margin - 1e-12) and np.all(plan.q_target <= hi - margin + 1e-12)
    # every probe moves its joint, and only its joints
    rest = plan.q_target[0]
    for s in plan.segments:
        rows = (plan.time >= s.body_start) & (plan.time < s.end)
        moved = np.abs(plan.q_target[rows] - rest).max(axis=0) > 1e-6
        assert set(np.array(JOINT_NAMES)[moved]) == set(s.joints), s


def test_signals_match_their_definitions():
    cfg = ProbeConfig(joints="index_1", rate=1000.0)
    plan = make_plan(cfg)
    i = JOINT_NAMES.index("index_1")
    rest = rest_pose()[i]
    seg = {s.kind: s for s in plan.segments}
    t, q = plan.time, plan.q_target[:, i] - rest
    st = seg["step"]
    up = (t >= st.body_start) & (t < st.body_start + cfg.step_hold - 1e-9)
    assert np.allclose(np.abs(q[up]), cfg.step_amplitude)
    rp = seg["ramp"]
    rising = (t >= rp.body_start) & (t < rp.body_start + 0.9 * cfg.ramp_amplitude / cfg.ramp_rate)
    slope = np.polyfit(t[rising], q[rising], 1)[0]
    assert abs(abs(slope) - cfg.ramp_rate) < 1e-9
    ch = seg["chirp"]
    rows = (t >= ch.body_start) & (t < ch.end)
    x, tt = q[rows], t[rows] - ch.body_start
    zc = tt[1:][np.sign(x[1:]) != np.sign(x[:-1])]
    # instantaneous frequency f0 + (f1 - f0) τ / T: half a period between zero crossings
    f_est = 1.0 / (2 * np.diff(zc))
    mid = 0.5 * (zc[1:] + zc[:-1])
    f_true = cfg.chirp_f0 + (cfg.chirp_f1 - cfg.chirp_f0) * mid / cfg.chirp_duration
    keep = (mid > 0.15 * cfg.chirp_duration) & (mid < 0.85 * cfg.chirp_duration)
    assert np.allclose(f_est[keep], f_true[keep], rtol=0.03)
    assert abs(x[0]) < 1e-6 and abs(x[-1]) < 1e-3 * cfg.chirp_amplitude * 10


def test_parallel_groups_and_timing():
    plan = make_plan(joints="index,thumb_2")
    groups = [s.joints for s in plan.segments if s.kind == "ramp"]
    assert groups == [("index_0",), ("index_1",), ("index_2", "thumb_2"), ("index_3",)]
    # each group runs the default kinds in order (step, ramp, chirp, step, chirp) before the next
    assert [s.kind for s in plan.segments] == ["step", "ramp", "chirp", "step", "chirp"] * 4
    assert [s.joints for s in plan.segments[:5]] == [("index_0",)] * 5
    seq = make_plan(joints="index,thumb_2", parallel_fingers=False)
    assert len(seq.segments) == 5 * 5
    for a, b in zip(plan.segments[:-1], plan.segments[1:]):
        assert a.end == pytest.approx(b.start) and b.body_start - b.start == pytest.approx(plan.config.settle)
    assert plan.time[-1] >= plan.segments[-1].end


def test_bad_settings_raise():
    with pytest.raises(ValueError, match="joints"):
        resolve_joints("pinky")
    with pytest.raises(ValueError, match="kinds"):
        make_plan(kinds=("sine",))
    with pytest.raises(ValueError, match="chirp_f1"):
        make_plan(chirp_f1=0.1)
    with pytest.raises(ValueError, match="rest"):
        make_plan(rest=[5.0] * 16)
    with pytest.raises(ValueError, match="rate"):
        make_plan(rate=0)
