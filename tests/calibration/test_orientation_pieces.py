"""The pieces of the Adam fit on their own (copskin/calibration/orientation.py): the gain's
least-squares start, the per-round design matrix against the spread it replaces, the Adam rounds'
bookkeeping, and which confidence the fit reports. Small sizes."""

import numpy as np
import pytest
import torch

from copskin.calibration.orientation import (FitConfig, _adam_rounds, _confidence, _initial_gain, _Mapping, _predict,
                                             _round_spread, predict_torques)
from copskin.calibration.problem import FitProblem, prepare
from copskin.calibration.synthetic import synthetic_recording
from copskin.tactile.rotations import random_rotation


@pytest.fixture(scope="module")
def small():
    rec, Rt, kin = synthetic_recording(T=60, idle=20, seed=5)
    return prepare(rec, kinematics=kin), torch.from_numpy(np.asarray(Rt))


def test_initial_gain_recovers_a_known_scale(small):
    """Torques that are exactly 1.7 × the gain-1 prediction: ``g₀ = Σ τ̂₁·τ / Σ‖τ̂₁‖² = 1.7``."""
    prob, Rt = small
    cfg = FitConfig()
    mp = _Mapping.start(prob, cfg)
    scaled = FitProblem(**{**prob.__dict__, "tau": 1.7 * _predict(prob, Rt, mp, cfg)})
    assert _initial_gain(scaled, Rt, mp, cfg) == pytest.approx(1.7, rel=1e-12)
    assert mp.values()[2] == 1.0 and mp.trainable(cfg) == [mp.log_gain]


def test_round_design_matrix_predicts_as_the_spread_it_replaces(small):
    prob, Rt = small
    cfg = FitConfig()
    mp = _Mapping.start(prob, cfg)
    X = _round_spread(prob, mp, cfg)
    assert X.shape == (4 * prob.num_samples, 9 * prob.array.num_taxels)
    R = random_rotation((prob.array.num_taxels,), 0.5, torch.Generator().manual_seed(0)) @ Rt
    args = (mp.log_sigma.exp(), mp.lam.abs(), mp.log_gain.exp())
    torch.testing.assert_close(predict_torques(prob, R, *args, X), predict_torques(prob, R, *args, None),
                               rtol=1e-10, atol=1e-14)
    assert _round_spread(prob, mp, FitConfig(mapping="sum")) == "sum"
    learnt = FitConfig(learn_mapping=True)
    assert _round_spread(prob, _Mapping.start(prob, learnt), learnt) is None


def test_adam_rounds_descend_and_move_the_points_only_between_rounds(small):
    prob, _ = small
    cfg = FitConfig(steps=15, rounds=1)
    raw = torch.nn.Parameter(prob.array.rotations.clone())
    seen = []
    out, losses = _adam_rounds(prob, raw, _Mapping.start(prob, cfg), cfg, lambda s, v: seen.append(s))
    assert out is prob and len(losses) == 15 and seen == list(range(15))
    assert losses[-1] < 0.5 * losses[0]
    cfg2 = FitConfig(steps=3, rounds=2)
    out2, losses2 = _adam_rounds(prob, torch.nn.Parameter(prob.array.rotations.clone()), _Mapping.start(prob, cfg2),
                                 cfg2)
    assert len(losses2) == 6 and out2 is not prob and not torch.equal(out2.points, prob.points)


def test_confidence_prefers_the_joint_covariance(small):
    prob, Rt = small
    cfg = FitConfig(flag_deg=2.0, min_samples=1)
    N = prob.array.num_taxels
    own = _confidence(prob, Rt, 0.75 * prob.array.pitch, cfg.lam, 1.0, 2e-3, cfg, {})
    joint = {"angle_std_deg": [3.0] + [0.1] * (N - 1)}
    std, samples, flagged = _confidence(prob, Rt, 0.75 * prob.array.pitch, cfg.lam, 1.0, 2e-3, cfg, joint)
    assert "angle_std_deg" not in joint  # taken from the summary
    np.testing.assert_array_equal(std, [3.0] + [0.1] * (N - 1))
    # flagged: above flag_deg (taxel 0 only) or active in fewer than min_samples frames
    assert flagged == sorted({0} | {i for i in range(N) if samples[i] < 1})
    np.testing.assert_array_equal(samples, own[1])
