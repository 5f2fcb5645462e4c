"""The shared pipeline pieces on their own: action arithmetic, delay ring buffers, noise."""

import math

import pytest
import torch

from copskin.tasks.actions import apply_actions
from copskin.tasks.delay import DelayBuffer, delay_steps
from copskin.tasks.noise import NoiseConfig, contact_noise, joint_noise

torch.set_num_threads(1)


def test_action_pipeline_arithmetic():
    lo, hi = torch.tensor([-1.0, -1.0, 0.0]), torch.tensor([1.0, 1.0, 0.06])
    q = torch.tensor([[0.0, 0.5, 0.0]], dtype=torch.float64)
    inc = torch.zeros_like(q)
    a = torch.tensor([[0.4, 3.0, 1.0]], dtype=torch.float64)  # the middle one clips to 1
    q1, inc1 = apply_actions(a, q, inc, lo, hi, scale=0.05, alpha=0.5)
    # u = 0.05 * clip(a) = (0.02, 0.05, 0.05); Δ = 0.5 u
    assert torch.allclose(inc1, torch.tensor([[0.01, 0.025, 0.025]], dtype=torch.float64))
    assert torch.allclose(q1, torch.tensor([[0.01, 0.525, 0.025]], dtype=torch.float64))
    a2 = torch.tensor([[-1.0, 0.0, 1.0]], dtype=torch.float64)
    q2, inc2 = apply_actions(a2, q1, inc1, lo, hi, scale=0.05, alpha=0.5)
    # Δ2 = 0.5 (-0.05, 0, 0.05) + 0.5 Δ1 = (-0.02, 0.0125, 0.0375); the last joint clamps at 0.06
    assert torch.allclose(inc2, torch.tensor([[-0.02, 0.0125, 0.0375]], dtype=torch.float64))
    assert torch.allclose(q2, torch.tensor([[-0.01, 0.5375, 0.06]], dtype=torch.float64))
    # constant action: the increment converges to scale * a geometrically
    qq, ii = q.clone(), inc.clone()
    for _ in range(40):
        qq, ii = apply_actions(torch.full_like(q, 0.2), qq, ii, -10 * torch.ones(3), 10 * torch.ones(3), 0.03, 0.5)
    assert torch.allclose(ii, torch.full_like(ii, 0.006), atol=1e-12)


def test_action_pipeline_rejects_bad_input():
    z = torch.zeros(2, 16)
    with pytest.raises(ValueError, match="finite"):
        apply_actions(torch.full((2, 16), float("nan")), z, z, -1, 1)
    with pytest.raises(ValueError, match="shape"):
        apply_actions(torch.zeros(2, 15), z, z, -1, 1)


def test_delay_impulse_per_environment():
    buf = DelayBuffer(3, (2,), max_delay=3)
    buf.set_delays(torch.tensor([0, 1, 3]))
    buf.reset(torch.arange(3), torch.zeros(3, 2))
    seen = []
    for t in range(6):
        x = torch.full((3, 2), 1.0 if t == 1 else 0.0)
        buf.push(x)
        seen.append(buf.get()[:, 0].tolist())
    first = [[t for t in range(6) if seen[t][e] == 1.0] for e in range(3)]
    assert first == [[1], [2], [4]]  # the impulse at t=1 appears d_e steps later, once


def test_delay_reset_fills_history_and_rounding():
    buf = DelayBuffer(2, (1,), max_delay=2)
    buf.set_delays(torch.tensor([2, 2]))
    for v in (1.0, 2.0, 3.0):
        buf.push(torch.full((2, 1), v))
    buf.reset(torch.tensor([1]), torch.tensor([[9.0]]))
    assert buf.get()[:, 0].tolist() == [1.0, 9.0]  # env 1 sees its new episode only
    assert delay_steps(torch.tensor([0.0, 0.05, 0.074, 0.075, 0.1]), 0.05).tolist() == [0, 1, 1, 2, 2]
    with pytest.raises(ValueError, match="delays"):
        buf.set_delays(torch.tensor([3, 0]))


def test_noise_samples_lie_in_the_table_ranges():
    cfg = NoiseConfig()
    g = torch.Generator().manual_seed(0)
    q = torch.zeros(4000, 16, dtype=torch.float64)
    dq = joint_noise(q, cfg, g)
    assert float(dq.abs().max()) <= 0.1 and float(dq.abs().max()) > 0.099
    assert abs(float(dq.mean())) < 0.002

    n, M = 20000, 4
    force = torch.tensor([0.0, 0.0, -1.5], dtype=torch.float64).expand(n, M, 3).clone()
    point = torch.tensor([0.002, -0.001, 0.004], dtype=torch.float64).expand(n, M, 3).clone()
    active = torch.ones(n, M, dtype=torch.bool)
    active[:, 3] = False
    f2, p2 = contact_noise(force, point, active, cfg, g)
    changed_f = (f2 != force).any(-1)
    frac = float(changed_f[:, :3].double().mean())
    assert abs(frac - 0.2) < 4 * math.sqrt(0.2 * 0.8 / (3 * n))
    ratio = f2.norm(dim=-1)[changed_f] / 1.5
    assert float(ratio.min()) >= 0.9 - 1e-12 and float(ratio.max()) <= 1.1 + 1e-12
    cosang = (f2[changed_f] * force[changed_f]).sum(-1) / (f2[changed_f].norm(dim=-1) * 1.5)
    angle = torch.arccos(cosang.clamp(-1, 1))
    assert float(angle.max()) <= 0.1 + 1e-9 and float(angle.max()) > 0.09
    changed_p = (p2 != point).any(-1)
    assert abs(float(changed_p[:, :3].double().mean()) - 0.2) < 4 * math.sqrt(0.2 * 0.8 / (3 * n))
    dp = (p2 - point)[changed_p]
    assert float(dp.abs().max()) <= 0.001 + 1e-15 and float(dp.abs().max()) > 0.00099
    # an idle module stays exactly zero-noise (no contact -> f = p = 0 stays so)
    assert not changed_f[:, 3].any() and not changed_p[:, 3].any()


def test_noise_is_reproducible_and_can_be_off():
    cfg = NoiseConfig()
    f = torch.randn(10, 4, 3, dtype=torch.float64)
    p = torch.randn(10, 4, 3, dtype=torch.float64)
    a = torch.ones(10, 4, dtype=torch.bool)
    r1 = contact_noise(f, p, a, cfg, torch.Generator().manual_seed(3))
    r2 = contact_noise(f, p, a, cfg, torch.Generator().manual_seed(3))
    assert torch.equal(r1[0], r2[0]) and torch.equal(r1[1], r2[1])
    off = NoiseConfig(enabled=False)
    assert contact_noise(f, p, a, off, torch.Generator())[0] is f
    with pytest.raises(ValueError, match="force_prob"):
        NoiseConfig(force_prob=1.5).validate()
