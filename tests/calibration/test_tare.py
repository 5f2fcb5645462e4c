"""The tare and its error: tare groups (problem.tare_torques), the joint refinement's tare
correction (copskin/calibration/joint.py), and collection at several calibration poses."""

import numpy as np
import pytest

from copskin.calibration.dataset import CalibrationRecording
from copskin.calibration.joint import JointConfig, refine_joint
from copskin.calibration.orientation import FitConfig, fit_orientations, orientation_errors_deg
from copskin.calibration.problem import prepare, tare_torques
from copskin.calibration.synthetic import synthetic_recording


def _two_pose_recording():
    """Index-tip frames at two poses: 10 idle + 5 contact each, idle torques pose-dependent."""
    rng = np.random.default_rng(0)
    poses = np.array([[0.0, 0.3, 0.3, 0.3], [0.0, 0.8, 0.6, 0.4]])
    q = np.repeat(poses, 15, axis=0) + 1e-4 * rng.standard_normal((30, 4))
    tau = np.repeat([[0.0, -0.03, -0.01, 0.0], [0.0, -0.05, -0.02, -0.01]], 15, axis=0) + 1e-3 * rng.standard_normal((30, 4))
    f = 0.002 * rng.standard_normal((30, 30, 3))
    contact = np.tile(np.r_[np.zeros(10, bool), np.ones(5, bool)], 2)
    f[contact, 3, 2] = 0.5
    rec = CalibrationRecording(q=q, tau=tau, taxel_forces=f, time=np.arange(30) * 0.05, module="index_tip", finger="index")
    return rec, contact


def test_tare_groups_follow_the_idle_frames_used():
    rec, contact = _two_pose_recording()
    rows = np.nonzero(contact)[0]
    tare, group, frames = tare_torques(rec, rows, ~contact, groups=True)
    assert sorted(frames.tolist()) == [10, 10]
    assert len(set(group[:5].tolist())) == 1 and len(set(group[5:].tolist())) == 1 and group[0] != group[5]
    np.testing.assert_allclose(tare[0], rec.tau[:10].mean(0))
    np.testing.assert_allclose(tare[7], rec.tau[15:25].mean(0))
    np.testing.assert_allclose(tare_torques(rec, rows, ~contact), tare)  # the plain call is unchanged
    rec.tau_tare = np.zeros((30, 4))  # a recording's own tare: no groups
    _, g2, f2 = tare_torques(rec, rows, ~contact, groups=True)
    assert g2 is None and f2 is None


def _common_tare_error(T, ratio, bound):
    rec, Rt, kin = synthetic_recording("index_tip", T=T, idle=200, response="kernel", tau_noise=0.002,
                                       taxel_noise=0.005, seed=0)
    delta = np.array([0.4, -0.4, 0.4, 0.4]) * 1e-3
    rec.tau[T:] -= delta
    off = fit_orientations(prepare(rec, kinematics=kin), FitConfig(tare_correction=False))
    on = fit_orientations(prepare(rec, kinematics=kin), FitConfig())
    assert on.joint["model"] == off.joint["model"] == "parallel"
    assert off.joint["tare_offset_Nm"] is None and off.joint["tare_note"] == "off"
    b = np.array(on.joint["tare_offset_Nm"])
    assert b.shape == (1, 4) and float(b[0] @ delta) > 0, b  # moved toward the injected error
    e_off = np.median(orientation_errors_deg(off.rotations, Rt))
    e_on = np.median(orientation_errors_deg(on.rotations, Rt))
    assert e_on < ratio * e_off and e_on < bound, (e_on, e_off)


def test_tare_correction_removes_a_common_tare_error_short():
    """As the test below on 300 contact frames, where the rotations are noisier (measured, seeds
    0–2: 1.79 / 1.30 / 1.73° median uncorrected, 1.30 / 0.93 / 1.18° corrected, ratio 0.68–0.73):
    the correction still moves toward the injected error and lowers the error."""
    _common_tare_error(300, 0.8, 1.5)


@pytest.mark.slow
def test_tare_correction_removes_a_common_tare_error():
    """Elastic-layer readings (the parallel model, where only the torques pin the common
    rotation): idle torques off by 0.4 mN·m per joint — 3σ of a 200-frame tare at 2 mN·m — shift
    every tared contact torque alike. Uncorrected, a common rotation absorbs it (measured 0.80°
    median); the correction estimates it and the error falls (0.36°)."""
    _common_tare_error(600, 0.6, 0.5)


def test_tare_groups_beyond_the_limit_are_left_uncorrected():
    rec, contact = _two_pose_recording()
    with pytest.warns(UserWarning, match="within"):  # all ten presses on one taxel
        prob = prepare(rec, min_contacts=5)
    assert len(prob.tare_frames) == 2
    jr = refine_joint(prob, prob.array.rotations, 1.0, JointConfig(max_tare_groups=1, iterations=2))
    assert jr.tare_offset is None and "2 tare groups" in jr.tare_note and jr.tare_note.startswith("not corrected")
    jr = refine_joint(prob, prob.array.rotations, 1.0, JointConfig(iterations=2))
    assert jr.tare_offset.shape == (2, 4) and np.isfinite(jr.tare_offset).all()
    with pytest.raises(ValueError, match="max_tare_groups"):
        JointConfig(max_tare_groups=0).validate()


def test_tare_correction_per_pose():
    """Two calibration poses, each tared from its own idle frames with opposite errors
    (+0.4 / −0.4 mN·m per joint): one offset per pose, each nearer its own pose's error than the
    other's. (The rotations are not asserted better here: opposite errors at two poses largely
    cancel in the uncorrected fit — measured at 500 contact frames per pose 0.17° without, 0.29°
    with the correction, whose eight offsets cost variance; over seeds and on MuJoCo presses the
    correction helps on average, docs/calibration.md.) 300 frames per pose: measured offsets
    0.63 / 0.59 mN·m from their own pose's error against 1.03 / 1.05 from the other's, median 0.30°."""
    from copskin.calibration.dataset import CalibrationRecording as Rec

    T = 300
    a, Rt, kin = synthetic_recording("index_tip", T=T, idle=200, response="kernel", tau_noise=0.002,
                                     taxel_noise=0.005, seed=4)
    b, _, _ = synthetic_recording("index_tip", T=T, idle=200, response="kernel", tau_noise=0.002,
                                  taxel_noise=0.005, seed=5, pose=(0.0, 0.8, 0.6, 0.4), rotations=Rt)
    deltas = (np.full(4, 0.4e-3), np.full(4, -0.4e-3))
    a.tau[T:] -= deltas[0]
    b.tau[T:] -= deltas[1]
    rec = Rec(q=np.concatenate([a.q, b.q]), tau=np.concatenate([a.tau, b.tau]),
              taxel_forces=np.concatenate([a.taxel_forces, b.taxel_forces]), time=np.arange(2 * (T + 200)) * 0.05,
              module="index_tip", finger="index")
    prob = prepare(rec)
    assert sorted(prob.tare_frames.tolist()) == [200, 200]
    on = fit_orientations(prob, FitConfig())
    first = int(prob.tare_group[0])  # the group of the first pose's contact frames
    off_b = np.array(on.joint["tare_offset_Nm"])
    mine, other = off_b[first], off_b[1 - first]
    assert np.linalg.norm(mine - deltas[0]) < np.linalg.norm(mine - deltas[1])
    assert np.linalg.norm(other - deltas[1]) < np.linalg.norm(other - deltas[0])
    assert np.median(orientation_errors_deg(on.rotations, Rt)) < 0.5


def test_collect_at_several_poses():
    from copskin.calibration.collect import MULTI_POSES, CollectConfig, collect

    col = collect(CollectConfig(module="index_tip", samples=60, poses=MULTI_POSES[:2], seed=1))
    q = col.recording.q
    near = [np.abs(q - np.array(p)).max(1) < 0.02 for p in MULTI_POSES[:2]]
    assert near[0].sum() == 30 and near[1].sum() == 30  # every frame held at one of the poses, split evenly
    idle = np.linalg.norm(col.force_s, axis=1) == 0
    assert (idle & near[0]).sum() == 3 and (idle & near[1]).sum() == 3  # each pose has its idle frames
    prob = prepare(col.recording)
    assert sorted(prob.tare_frames.tolist()) == [3, 3]
    assert CollectConfig.from_dict(col.config.to_dict()).poses == MULTI_POSES[:2]
    with pytest.raises(ValueError, match=r"poses\[1\]"):
        CollectConfig(poses=((0.0, 0.3, 0.3, 0.3), (0.0, 0.3, 0.3))).validate()
    with pytest.raises(ValueError, match="pose"):
        CollectConfig(pose=(0.0, 9.0, 0.3, 0.3)).validate()
