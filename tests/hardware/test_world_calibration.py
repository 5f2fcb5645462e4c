"""A calibration recording through the emulated world's skin (``calibrate collect --world emulator``):
the presses' contacts → WorldSkin counts → the client's tare and decoder → taxel-frame readings."""

from dataclasses import replace

import numpy as np
import pytest
import torch

from copskin.calibration.collect import CollectConfig
from copskin.hardware.world import WorldSkin
from copskin.hardware.world_calibration import collect_through_world
from copskin.hardware.world_config import WorldConfig, default_world_path


@pytest.fixture(scope="module")
def quiet():
    """real.yaml's skin (elastic, 8° rotations, ±20 % gains, offsets) without noise or drift."""
    w = WorldConfig.load(default_world_path())
    return replace(w, skin=replace(w.skin, noise_counts=0.0, temp_coeff_counts_per_k=0.0))


@pytest.fixture(scope="module")
def small():
    return CollectConfig(samples=40, nthread=2)


def _sensor_forces(world, module, force_s, point_s):
    """What the world's skin feels (sensor frame) for each press."""
    from copskin.hardware.world_calibration import _Contact
    from copskin.robot.hand_data import MODULE_PLACEMENTS
    from copskin.robot.pads import pad_normals

    skin = WorldSkin(world, [module])
    sl = skin.layout.slice(module)
    nrm = pad_normals(MODULE_PLACEMENTS[module].kind, point_s)
    out = []
    for f, p, n in zip(force_s, point_s, nrm):
        on = np.linalg.norm(f) > 0
        out.append(skin.forces(_Contact(f, p, n, on))[sl] if on else np.zeros((sl.stop - sl.start, 3)))
    return np.stack(out)


def test_readings_are_the_skin_forces_in_the_true_taxel_frames(quiet, small):
    """With the world's true calibration the client's readings, turned by the world's true
    rotations, are the forces the skin felt (to the counts' rounding, 1 count ≈ 1.4 mN); the
    truth returned is the world's, 8° from nominal; nominal gains scale each axis by
    gain_true / 700."""
    from copskin.calibration.collect import collect
    from copskin.calibration.orientation import orientation_errors_deg
    from copskin.tactile.cop import taxel_to_sensor
    from copskin.tactile.xela import allegro_right

    truth = WorldSkin.true_calibration(quiet)
    rec, rot, info = collect_through_world(small, quiet, truth, hold="stiff")
    ref = collect(small)  # the same presses (same seed)
    assert np.allclose(rec.q, ref.recording.q) and np.allclose(rec.tau, ref.recording.tau)
    felt = _sensor_forces(quiet, "index_tip", ref.force_s, ref.point_s)
    got = taxel_to_sensor(torch.from_numpy(rec.taxel_forces), torch.from_numpy(rot)).numpy()
    assert np.abs(felt).max() > 0.1 and np.abs(got - felt).max() < 3e-3
    idle = np.linalg.norm(ref.force_s, axis=1) == 0
    assert idle.sum() >= 3 and np.abs(rec.taxel_forces[idle]).max() < 2e-3
    sl = truth.layout.slice("index_tip")
    assert np.allclose(rot, truth.rotations[sl])
    assert np.allclose(orientation_errors_deg(allegro_right()["index_tip"].rotations_np, rot), 8.0, atol=1e-6)
    assert info["hold"] == "stiff" and info["frictionloss"] == 0.0
    nominal, _, _ = collect_through_world(small, quiet, None, hold="stiff")
    ratio = truth.gain[sl] / 700.0  # nominal readings = true readings × gain_true / gain_nominal
    big = np.abs(rec.taxel_forces) > 0.05
    assert np.allclose((nominal.taxel_forces / np.where(big, rec.taxel_forces, 1))[big],
                       np.broadcast_to(ratio, rec.taxel_forces.shape)[big], rtol=0.05)


def test_world_hold_is_the_world_servos_at_the_session_gains(quiet, small):
    rec, _, info = collect_through_world(small, quiet, None, hold="world")
    assert info["kp"] == pytest.approx(170.0) and info["kv"] == pytest.approx(2.6)
    assert info["frictionloss"] == pytest.approx(0.02)
    with pytest.raises(ValueError, match="hold"):
        collect_through_world(small, quiet, None, hold="soft")


def test_cli_collect_world_writes_the_world_truth(tmp_path):
    from copskin.calibration.calibfile import load_calibration
    from copskin.calibration.dataset import load_recording
    from copskin.cli import main

    out = tmp_path / "d.h5"
    assert main(["calibrate", "collect", "--world", "emulator", "--samples", "30", "--hold", "stiff",
                 "--out", str(out)]) == 0
    rec = load_recording(out)
    assert rec.num_frames == 30 and rec.attrs.get("hold") == "stiff"
    truth = load_calibration(out.with_suffix(".truth.yaml"))["rotations"]
    w = WorldConfig.load(default_world_path())
    cal = WorldSkin.true_calibration(w)
    assert np.allclose(truth, cal.rotations[cal.layout.slice("index_tip")])
    assert main(["calibrate", "collect", "--world", "emulator", "--samples", "30", "--world-calibration",
                 str(tmp_path / "missing.yaml"), "--out", str(out)]) == 2


def test_thumb_collects_through_the_world_at_its_default_pose():
    """The thumb at its default pose (0.6, 0.3, 0.3, 0.3) on real.yaml, the world's hold: the
    presses come to rest (issue 18: at (0, 0.3, 0.3, 0.3), 12 643 rejected and collect gave up;
    measured at the new default, 2400 samples: 2160 contacts kept, 923 rejected, 70 % accepted),
    and its dead taxel 23, masked by the client, is refused by the fit until declared dead."""
    from copskin.calibration.problem import prepare

    w = WorldConfig.load(default_world_path())
    cfg = CollectConfig(module="thumb_tip", samples=60, nthread=2)
    rec, rot, info = collect_through_world(cfg, w, WorldSkin.true_calibration(w), hold="world")
    assert rec.num_frames == 60 and info["rejected"] < 54  # more than half of the presses accepted
    assert np.abs(rec.q - np.array([0.6, 0.3, 0.3, 0.3])).max() < 0.02
    assert info["dead_taxels"] == [23] and np.ptp(rec.taxel_forces[:, 23]) == 0.0
    with pytest.raises(ValueError, match="taxel 23, axis x"):
        prepare(rec)
    prob = prepare(rec, dead=(23,))
    assert prob.counts["contact"] >= 45 and prob.array.num_taxels == rec.num_taxels - 1
