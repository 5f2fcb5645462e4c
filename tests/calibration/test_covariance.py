"""The joint refinement's per-frame blocks may carry no information in some direction (issue 16,
item 5: a singular ``V`` at the covariance step on a fresh machine). A frame whose torques see
nothing (zero torque map) leaves the force along the readings' direction unconstrained in the
parallel model; such directions are dropped (pseudo-inverse), not inverted."""

import numpy as np
import torch

from copskin.calibration.joint import JointConfig, refine_joint
from copskin.calibration.schur import block_pinv as _block_pinv
from copskin.calibration.problem import prepare
from copskin.calibration.synthetic import synthetic_recording


def test_block_pinv_drops_empty_directions():
    g = torch.Generator().manual_seed(0)
    A = torch.randn(5, 6, 4, generator=g, dtype=torch.float64) * 1e3
    V = A @ A.transpose(-1, -2)  # rank 4 of 6, entries ~1e6: + 1e-12 I is lost to rounding
    Vi, dropped = _block_pinv(V)
    assert torch.isfinite(Vi).all() and dropped == 5 * 2
    np.testing.assert_allclose((V @ Vi @ V).numpy(), V.numpy(), rtol=1e-8, atol=1e-6 * float(V.abs().max()))
    full = V + torch.eye(6, dtype=torch.float64) * 1e3
    np.testing.assert_allclose(_block_pinv(full)[0].numpy(), torch.linalg.inv(full).numpy(), rtol=1e-9, atol=1e-15)


def test_information_free_frames_change_nothing():
    rec, Rt, kin = synthetic_recording("index_tip", T=160, idle=30, response="kernel", tau_noise=0.002,
                                       taxel_noise=0.005, seed=4)
    prob = prepare(rec, kinematics=kin)
    cfg = JointConfig(model="parallel", gains="none", point_prior_pitch=0.02, tare=False, iterations=15)
    ref = refine_joint(prob, prob.array.rotations, 1.0, cfg)
    # three frames whose torques carry nothing: zero torque map (and torques), same readings
    C, tau = prob.torque_maps.clone(), prob.tau.clone()
    C[:3], tau[:3] = 0.0, 0.0
    bad = prob.__class__(**{**prob.__dict__, "torque_maps": C, "tau": tau})
    bad.kinematics = _ZeroRows(prob.kinematics, prob.q[:3])
    out = refine_joint(bad, prob.array.rotations, 1.0, cfg)
    assert np.isfinite(out.angle_std_deg).all()
    assert out.dropped_directions >= 3
    e = np.degrees(np.arccos(np.clip((np.einsum("nij,nij->n", out.rotations.numpy(), ref.rotations.numpy()) - 1) / 2, -1, 1)))
    assert e.max() < 1.0, e.max()
    assert np.median(out.angle_std_deg) < 2.0 * np.median(ref.angle_std_deg) + 0.05


class _ZeroRows:
    """Kinematics whose torque maps vanish at the first rows' poses (the frames made blind)."""

    def __init__(self, kin, q_blind):
        self.kin, self.q_blind = kin, np.asarray(q_blind)

    def torque_maps(self, q, p):
        C = self.kin.torque_maps(q, p)
        C[: len(self.q_blind)] = 0.0
        return C
