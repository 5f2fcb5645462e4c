import numpy as np
import pytest
import torch

from copskin.calibration.collect import CollectConfig, collect
from copskin.calibration.kinematics import ModuleKinematics
from copskin.calibration.orientation import orientation_errors_deg


@pytest.fixture(scope="module")
def small():
    torch.set_num_threads(1)
    return collect(CollectConfig(samples=60, idle_fraction=0.2, nthread=1, tau_noise=0.0, taxel_noise=0.0, seed=4))


def test_torques_balance_mujoco_contact(small):
    """Tared actuator torques equal −Jᵀ f of MuJoCo's own contact (hand model Jacobian)."""
    rec = small.recording
    contact = np.linalg.norm(small.force_s, axis=1) > 0
    assert contact.sum() == 48 and (~contact).sum() == 12
    tare = rec.tau[~contact].mean(0)
    assert np.abs(tare).max() > 0.01  # gravity is on
    C = ModuleKinematics(rec.module).torque_maps(rec.q[contact], small.point_s[contact])
    pred = np.einsum("tkj,tj->tk", C, small.force_s[contact])
    err = rec.tau[contact] - tare - pred
    assert np.sqrt((err ** 2).mean()) < 5e-4, np.sqrt((err ** 2).mean())
    assert np.sqrt((pred ** 2).mean()) > 0.02


def test_readings_and_hidden_rotations(small):
    rec = small.recording
    contact = np.linalg.norm(small.force_s, axis=1) > 0
    assert np.abs(rec.taxel_forces[~contact]).max() == 0.0  # no noise requested: idle reads zero
    # force magnitudes in range; shear within the configured ratio
    mag = np.linalg.norm(small.force_s[contact], axis=1)
    assert mag.min() > 0.25 and mag.max() < 2.1
    e = orientation_errors_deg(small.true_rotations, __import__("copskin.tactile.xela", fromlist=["x"]).allegro_right()["index_tip"].rotations_np)
    assert e.max() <= 30.0 + 1e-9 and e.mean() > 5.0


def test_bad_config():
    with pytest.raises(ValueError, match="not on a finger"):
        CollectConfig(module="palm_2").validate()
    with pytest.raises(ValueError, match="shear"):
        CollectConfig(shear=1.5).validate()


def test_thumb_collects_at_its_default_pose():
    """The thumb's default pose lies inside its joint ranges (thumb_0 ∈ [0.263, 1.396] rad), so the
    hold keeps the joint where the presses are aimed and the actuators carry every press's torque
    (issue 18: at the fingers' (0, 0.3, 0.3, 0.3) thumb_0 rested on its limit, 0.263 rad from the
    planned pad; 136 of 200 probes missed it). Measured, 300 samples, seed 0: 270 contacts kept,
    146 presses rejected (65 % accepted; index_tip at its default: 68.5 % of 200)."""
    from copskin.calibration.collect import default_pose

    torch.set_num_threads(1)
    cfg = CollectConfig(module="thumb_tip", samples=100, idle_fraction=0.2, nthread=1, tau_noise=0.0,
                        taxel_noise=0.0, seed=4)
    assert cfg.pose_list() == [default_pose("thumb_tip")] == [(0.6, 0.3, 0.3, 0.3)]
    res = collect(cfg)
    rec = res.recording
    contact = np.linalg.norm(res.force_s, axis=1) > 0
    assert contact.sum() == 80
    assert res.rejected < contact.sum(), res.rejected  # more than half of the presses accepted
    np.testing.assert_allclose(rec.q, np.tile(cfg.pose_list()[0], (len(rec.q), 1)), atol=5e-3)  # held at the pose
    tare = rec.tau[~contact].mean(0)
    C = ModuleKinematics("thumb_tip").torque_maps(rec.q[contact], res.point_s[contact])
    pred = np.einsum("tkj,tj->tk", C, res.force_s[contact])
    err = rec.tau[contact] - tare - pred
    assert np.sqrt((err ** 2).mean()) < 5e-4 < np.sqrt((pred ** 2).mean()) / 20, np.sqrt((err ** 2).mean())
    assert CollectConfig.from_dict(cfg.to_dict()).pose_list() == cfg.pose_list()


def test_pose_outside_the_joint_range_is_an_error_naming_the_joint():
    with pytest.raises(ValueError, match=r"CollectConfig pose: thumb_0 = 0 rad is outside its range \[0.263, 1.396\]"):
        CollectConfig(module="thumb_tip", pose=(0.0, 0.3, 0.3, 0.3)).validate()
    with pytest.raises(ValueError, match=r"poses\[1\]: index_0 = 0.5 rad is outside its range \[-0.47, 0.47\]"):
        CollectConfig(poses=((0.0, 0.3, 0.3, 0.3), (0.5, 0.3, 0.3, 0.3))).validate()
    from copskin.calibration.collect import MULTI_POSES, THUMB_MULTI_POSES, multi_poses

    assert multi_poses("thumb_tip") == THUMB_MULTI_POSES and multi_poses("ring_middle") == MULTI_POSES
    CollectConfig(module="thumb_tip", poses=THUMB_MULTI_POSES).validate()
