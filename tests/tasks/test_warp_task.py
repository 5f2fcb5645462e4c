"""The balance task on backend="warp" (MuJoCo Warp on Warp's CPU device, seen through the host
mirror) against backend="batch": the same seed gives the same randomization, and a few control
steps agree in joint state, sensed contact force, CoP point and reward. Skipped where
mujoco_warp is not installed (``copskin[warp]``)."""

import os

import pytest
import torch

pytest.importorskip("mujoco_warp", reason="MuJoCo Warp not installed: pip install 'copskin[warp]'")

from copskin import tasks  # noqa: E402

torch.set_num_threads(1)
DEV = os.environ.get("COPSKIN_TEST_WARP_DEVICE", "cpu")  # a GPU session sets cuda (docs/gpu.md)


def test_balance_on_warp_matches_batch():
    kw = dict(num_envs=2, obs="cop", seed=3)
    eb = tasks.make("balance", **kw)
    ew = tasks.make("balance", backend="warp", warp_device=DEV, **kw)
    assert ew.backend.qpos.dtype == torch.float64 and ew.backend.dev.qpos.dtype == torch.float32
    # per-world randomization reached the device: ball masses differ between worlds and match
    bm = eb.backend.field("body_mass")[:, eb.ball_id]
    wm = ew.backend.dev.field("body_mass")[:, ew.ball_id].double().cpu().numpy()
    assert abs(bm[0] - bm[1]) > 1e-3 and abs(wm - bm).max() < 1e-6
    worst = dict(qpos=0.0, force=0.0, point=0.0, reward=0.0, grazing=0.0)
    # zero actions: the hand holds its pose, the plate and ball settle and roll (0.3 s at 20 Hz).
    # (With random actions a fingertip can leave the plate one step earlier on one backend at a
    # grazing touch, and the trajectories then part by ~3e-3 rad within 0.2 s: see docs/gpu.md.)
    a = torch.zeros(2, 16)
    for _ in range(6):
        _, rb, db, _ = eb.step(a)
        _, rw, dw, _ = ew.step(a)
        assert not db.any() and not dw.any()
        # a module may switch on one step earlier or later at a grazing touch (float32): only there
        differ = eb.contact.active != ew.contact.active
        worst["grazing"] = max(worst["grazing"], float(eb.contact.force[differ].norm(dim=-1).max()) if differ.any() else 0.0)
        worst["qpos"] = max(worst["qpos"], float((eb.backend.qpos - ew.backend.qpos).abs().max()))
        worst["force"] = max(worst["force"], float((eb.contact.force - ew.contact.force).abs().max()))
        both = (eb.contact.active & ew.contact.active).unsqueeze(-1)
        worst["point"] = max(worst["point"], float(((eb.contact.point - ew.contact.point) * both).abs().max()))
        worst["reward"] = max(worst["reward"], float((rb - rw).abs().max()))
    assert bool(eb.contact.active.any())  # the fingertips touch the plate: forces are compared
    assert float(eb.contact.force.norm(dim=-1).max()) > 0.05
    # float32 against float64 (measured: qpos 2.4e-6, force 3.8e-5 N, point 1.1e-7 m, reward 1.5e-6)
    assert worst["qpos"] < 5e-5, worst
    assert worst["force"] < 1e-3, worst    # N
    assert worst["point"] < 1e-5, worst    # m, sensor frame
    assert worst["reward"] < 1e-4, worst
    assert worst["grazing"] < 2e-2, worst  # N


def test_warp_capacities_are_config():
    env = tasks.make("balance", num_envs=1, obs="cop", seed=0, backend="warp", warp_device=DEV,
                     warp_nconmax=32, warp_njmax=96)
    assert (env.backend.dev.d.naconmax, env.backend.dev.d.njmax) == (32, 96)
    with pytest.raises(ValueError, match="warp_njmax"):
        tasks.make_config("balance", warp_njmax=-1)
