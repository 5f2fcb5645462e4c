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
