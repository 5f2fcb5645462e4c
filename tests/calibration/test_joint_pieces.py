"""The pieces of the joint refinement on their own (copskin/calibration/joint_model.py, schur.py,
joint.py): the Gauss–Newton blocks are those of the dense Jacobian, the Schur step is the dense
normal equations' solution, the linearised gradient is the cost's (central differences), and the
start and χ² follow their definitions. Tiny sizes: these run in well under a second."""

import math

import pytest
import torch

from copskin.calibration import joint_model as jm
from copskin.calibration.joint import JointConfig, _joint_model, _noise_levels, _parameter_map, _reduced_chi2, _start
from copskin.calibration.problem import prepare
from copskin.calibration.schur import schur_step
from copskin.calibration.synthetic import synthetic_recording


def _blocks_from_dense(J, r, S, k, K):
    """The blocks of the dense normal equations of ``J`` (columns: S·k locals, then K globals)."""
    H, g = J.T @ J, J.T @ r
    V = torch.stack([H[t * k:(t + 1) * k, t * k:(t + 1) * k] for t in range(S)])
    W = torch.stack([H[S * k:, t * k:(t + 1) * k] for t in range(S)])
    return H, g, V, g[:S * k].reshape(S, k), H[S * k:, S * k:], g[S * k:], W


def _random_structured_jacobian(S, k, K, rows, g):
    """A Jacobian whose row block t sees frame t's locals and all globals."""
    J = torch.zeros(S * rows, S * k + K, dtype=torch.float64)
    for t in range(S):
        J[t * rows:(t + 1) * rows, t * k:(t + 1) * k] = torch.randn(rows, k, generator=g, dtype=torch.float64)
        J[t * rows:(t + 1) * rows, S * k:] = torch.randn(rows, K, generator=g, dtype=torch.float64)
    return J


@pytest.mark.parametrize("tied", [False, True])
@pytest.mark.parametrize("mu", [0.0, 0.5])
def test_schur_step_solves_the_dense_normal_equations(tied, mu):
    S, k, K = 5, 6, 8
    g = torch.Generator().manual_seed(0)
    J = _random_structured_jacobian(S, k, K, 9, g)
    r = torch.randn(J.shape[0], generator=g, dtype=torch.float64)
    H, grad, V, gl, U, gth, W = _blocks_from_dense(J, r, S, k, K)
    # tied: the last two globals are one parameter (θ = E φ)
    E = torch.eye(K, dtype=torch.float64) if not tied else torch.cat(
        [torch.eye(K - 1, dtype=torch.float64), torch.eye(K - 1, dtype=torch.float64)[-1:]], 0)
    dglob, dx = schur_step(V, gl, U, gth, W, E, mu)
    # the damping scales the diagonal of every block in the globals' own coordinates θ, before tying
    T = torch.block_diag(torch.eye(S * k, dtype=torch.float64), E)  # all unknowns → the free ones
    step = -torch.linalg.solve(T.T @ (H + mu * torch.diag(torch.diagonal(H))) @ T, T.T @ grad)
    full = T @ step
    torch.testing.assert_close(dx, full[:S * k].reshape(S, k), rtol=1e-8, atol=1e-10)
    torch.testing.assert_close(dglob, full[S * k:], rtol=1e-8, atol=1e-10)
    if tied:
        assert float(dglob[-1]) == float(dglob[-2])


def test_gauss_newton_blocks_are_those_of_the_dense_jacobian():
    """Rows per frame: 4 torque rows (locals only), then 3 per taxel (locals and that taxel's θ_i)."""
    S, N = 3, 2
    g = torch.Generator().manual_seed(1)
    Jt = torch.randn(S, 4, 6, generator=g, dtype=torch.float64)
    Jf = torch.randn(S, N, 3, 6, generator=g, dtype=torch.float64)
    Jg = torch.randn(S, N, 3, 4, generator=g, dtype=torch.float64)
    rt = torch.randn(S, 4, generator=g, dtype=torch.float64)
    rf = torch.randn(S, N, 3, generator=g, dtype=torch.float64)
    rows = 4 + 3 * N
    J = torch.zeros(S * rows, 6 * S + 4 * N, dtype=torch.float64)
    r = torch.zeros(S * rows, dtype=torch.float64)
    for t in range(S):
        J[t * rows:t * rows + 4, 6 * t:6 * t + 6] = Jt[t]
        r[t * rows:t * rows + 4] = rt[t]
        for i in range(N):
            a = t * rows + 4 + 3 * i
            J[a:a + 3, 6 * t:6 * t + 6] = Jf[t, i]
            J[a:a + 3, 6 * S + 4 * i:6 * S + 4 * i + 4] = Jg[t, i]
            r[a:a + 3] = rf[t, i]
    _, _, V0, gl0, U0, gth0, W0 = _blocks_from_dense(J, r, S, 6, 4 * N)
    V, gl, U, gth, W = jm.gauss_newton_blocks(Jt, Jf, Jg, rt, rf)
    torch.testing.assert_close(V, V0)
    torch.testing.assert_close(gl, gl0)
    torch.testing.assert_close(torch.block_diag(*U), U0)
    torch.testing.assert_close(gth.reshape(-1), gth0)
    torch.testing.assert_close(W, W0)


@pytest.fixture(scope="module")
def small_problem():
    rec, Rt, kin = synthetic_recording("index_tip", T=10, idle=10, tau_noise=0.002, taxel_noise=0.005, seed=1)
    # ten contact frames (prepare asks for 20 by default): enough for every block, fast to differentiate
    return prepare(rec, kinematics=kin, min_contacts=10)


def _perturbed_state(m, s, g):
    """Away from every stationary point: points off their start, offsets nonzero, gains ≠ 1."""
    N = s.R.shape[0]
    return jm.State(s.R, 0.1 * torch.randn(N, generator=g, dtype=torch.float64), s.f * 1.1,
                    s.p + 2e-4 * torch.randn(*s.p.shape, generator=g, dtype=torch.float64),
                    s.b + 1e-3 * torch.randn(*s.b.shape, generator=g, dtype=torch.float64))


@pytest.mark.parametrize("model", ["cop", "parallel"])
def test_linearised_gradient_is_the_cost_gradient(small_problem, model):
    """``g = Jᵀ r`` (plus the priors') from the analytic rows equals ``∂Φ/∂(x, θ)`` by central
    differences, the rotations moved on the left (``R ← exp([δω]×) R``), so every row and the tare
    blocks' gradient agree with the residuals they differentiate."""
    prob = small_problem
    cfg = JointConfig(model=model, gains="taxel" if model == "cop" else "none")
    st, sf = _noise_levels(prob, cfg)
    m = _joint_model(prob, cfg, st, sf)
    assert m.tare.G == 1  # one pose: one tare group, so its blocks are exercised
    s0, _ = _start(m, prob.array.rotations, 1.0, cfg, None)
    s = _perturbed_state(m, s0, torch.Generator().manual_seed(2))
    _, gl, _, gth, _ = jm.linearise(m, s, jm.residuals(m, s))
    S, N, G = s.f.shape[0], s.R.shape[0], s.b.shape[0]
    K = 4 * N + 4 * G

    def phi(st_):
        return jm.cost(m, jm.residuals(m, st_), st_)

    h = 1e-7
    fd_l = torch.zeros(S, 6, dtype=torch.float64)
    for j in range(6 * S):
        e = torch.zeros(S * 6, dtype=torch.float64)
        e[j] = h
        up, dn = (jm.apply_step(s, torch.zeros(K, dtype=torch.float64), sgn * e.reshape(S, 6)) for sgn in (1, -1))
        fd_l.view(-1)[j] = (phi(up) - phi(dn)) / (2 * h)
    fd_g = torch.zeros(K, dtype=torch.float64)
    for j in range(K):
        e = torch.zeros(K, dtype=torch.float64)
        e[j] = h
        up, dn = (jm.apply_step(s, sgn * e, torch.zeros(S, 6, dtype=torch.float64)) for sgn in (1, -1))
        fd_g[j] = (phi(up) - phi(dn)) / (2 * h)
    scale = max(float(gl.abs().max()), float(gth.abs().max()))
    assert float((gl - fd_l).abs().max()) < 1e-6 * scale, float((gl - fd_l).abs().max()) / scale
    assert float((gth - fd_g).abs().max()) < 1e-6 * scale, float((gth - fd_g).abs().max()) / scale
    if model == "parallel":  # no point or gain dependence of the readings' residuals
        assert float(gth.reshape(-1)[:4 * N].reshape(N, 4)[:, 3].abs().max()) == 0.0


def test_start_forces_are_least_squares_and_blind_frames_start_at_the_readings(small_problem):
    prob = small_problem
    cfg = JointConfig(gains="global")
    m = _joint_model(prob, cfg, *_noise_levels(prob, cfg))
    s, forces = _start(m, prob.array.rotations, 1.25, cfg, None)
    # normal equations of min ‖C₀ f − τ‖: C₀ᵀ (C₀ f − τ) = 0
    res = torch.einsum("sij,sj->si", m.C0, s.f) - m.tau
    assert float(torch.einsum("sij,si->sj", m.C0, res).abs().max()) < 1e-10
    assert torch.allclose(s.ls, torch.full_like(s.ls, math.log(1.25)))
    assert torch.equal(s.p, m.p0) and s.b.shape == (1, 4) and not s.b.any()
    blind = m._replace(tau=m.tau.clone())
    blind.tau[0] = 0.0  # its torques give no force
    s_b, _ = _start(blind, prob.array.rotations, 1.0, cfg, None)
    torch.testing.assert_close(s_b.f[0], torch.einsum("nij,nj->i", prob.array.rotations, m.a[0]))


def test_start_forces_are_the_same_bits_every_time(small_problem):
    """The least-squares start goes through an SVD driver (gelsd): the same problem gives the
    same bits on every call (the default gelsy's last bits varied from run to run)."""
    prob = small_problem
    cfg = JointConfig(gains="global")
    m = _joint_model(prob, cfg, *_noise_levels(prob, cfg))
    first = _start(m, prob.array.rotations, 1.0, cfg, None)[0].f
    for _ in range(5):
        assert torch.equal(_start(m, prob.array.rotations, 1.0, cfg, None)[0].f, first)


def test_reduced_chi2_counts_rows_and_unknowns(small_problem):
    prob = small_problem
    for model, per_taxel in (("cop", 3), ("parallel", 2)):
        cfg = JointConfig(model=model, gains="global")
        m = _joint_model(prob, cfg, *_noise_levels(prob, cfg))
        S, N, G = m.a.shape[0], m.a.shape[1], m.tare.G
        E = _parameter_map(m, cfg.gains)
        assert E.shape == (4 * N + 4 * G, 3 * N + (1 if model == "cop" else 0) + 4 * G)
        r = jm.Residuals(torch.zeros(S, 4), torch.zeros(S, N, 3), None, None, None)
        dof = 4 * S + per_taxel * N * S + 3 * S + 4 * G - 6 * S - E.shape[1]
        assert _reduced_chi2(m, r, 0.5 * dof, E) == pytest.approx(1.0, rel=1e-12)
