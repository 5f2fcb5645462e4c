"""torch quaternion helpers against MuJoCo's own (mju_mulQuat, mju_rotVecQuat, mju_euler2Quat)."""

import numpy as np
import pytest
import torch

mujoco = pytest.importorskip("mujoco")

from copskin.tasks.quat import peg_tilt, quat_mul_t, quat_rotate_t, rpy_quat_t  # noqa: E402


def _rand_quat(rng, n):
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def test_against_mujoco():
    rng = np.random.default_rng(0)
    a, b = _rand_quat(rng, 8), _rand_quat(rng, 8)
    v = rng.normal(size=(8, 3))
    ab = quat_mul_t(torch.from_numpy(a), torch.from_numpy(b)).numpy()
    rv = quat_rotate_t(torch.from_numpy(a), torch.from_numpy(v)).numpy()
    for i in range(8):
        ref = np.zeros(4)
        mujoco.mju_mulQuat(ref, a[i], b[i])
        np.testing.assert_allclose(ab[i], ref, atol=1e-12)
        ref = np.zeros(3)
        mujoco.mju_rotVecQuat(ref, v[i], a[i])
        np.testing.assert_allclose(rv[i], ref, atol=1e-12)
    r, p, y = (torch.from_numpy(rng.uniform(-1, 1, 8)) for _ in range(3))
    q = rpy_quat_t(r, p, y).numpy()
    for i in range(8):
        ref = np.zeros(4)
        mujoco.mju_euler2Quat(ref, np.array([r[i], p[i], y[i]]), "XYZ")  # extrinsic x, y, z
        np.testing.assert_allclose(np.abs(q[i] @ ref), 1.0, atol=1e-12)


def test_tilt():
    t = torch.tensor([0.0, 0.3, 1.2], dtype=torch.float64)
    q = rpy_quat_t(t, torch.zeros(3, dtype=torch.float64), torch.full((3,), 2.0, dtype=torch.float64))
    np.testing.assert_allclose(peg_tilt(q), t, atol=1e-12)  # yaw does not tilt the axis
