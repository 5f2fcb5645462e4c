"""The differentiable two-way mapping between 3-axis taxel forces and the CoP.

All vectors are in the sensor frame ``S`` of one taxel array (metres, newtons); forces act on
the robot link, normals ``n_i`` point inward (a press has ``f · n_i > 0``).

Stress-spread model (paper Sec. 3.2). For a contact force ``f`` at the point ``p``:

* ``d_i = ‖p_i − p‖``, Gaussian spread ``w_i = exp(−d_i² / 2σ²)``;
* surface normal at the point by inverse-distance weighting ``n = normalize(Σ n_i / d_i)``;
* direction to the taxel ``v_i = (p_i − p)/d_i`` and blended direction
  ``b_i = normalize(w_i n_i + (1 − w_i) v_i)``;
* ``M_i = w_i (b_i nᵀ + I − n nᵀ)`` and the taxel forces ``f_i = M_i f``  (:func:`cop_to_taxels`).

Inverse problem (:func:`taxels_to_cop`):

* ``method="paper"`` — exactly the paper: active set ``A = {i : ‖f_i‖ > ε}``, point
  ``p = Σ_A ‖f_i‖ p_i / Σ_A ‖f_i‖``, and ``f = (AᵀA + λ²I)⁻¹ Aᵀ b`` over the active taxels.
  The force-weighted mean pulls ``p`` toward the middle of the active patch (toward the array
  centre at its edges) and, on a curved array, inside the surface.
* ``method="refined"`` — ours: the maximum-likelihood fit of the same model to *all* taxel
  readings. Start from the paper's point, take a closed-form Gaussian fit of ``log ‖f_i‖``
  (exact for a normal load, since then ``‖f_i‖ = |f_n| w_i``), project onto the taxel surface,
  then run a fixed number of Gauss–Newton steps on ``Σ_i ‖M_i(p) f − f_i‖²`` over the point
  (in the surface tangent plane) and the force jointly; the force is the regularised
  least-squares solution at the final point. Fixed iteration count: batched, differentiable.

Guards (paper_spec "Decisions"): distances are ``sqrt(d² + δ²)`` with ``δ = 1e-4 · pitch``, so a
taxel coinciding with the point dominates the normal, has ``v_i = 0`` and ``w_i = 1``; no active
taxel gives force 0, point 0, normal 0 and ``active = False``; nothing produces NaN.

Defaults (:class:`CoPModel`):

* ``σ = 0.75 · pitch``: a press centred on a taxel reaches its four neighbours at
  ``exp(−1/(2·0.75²)) ≈ 41 %``. The uSkin cover is one continuous elastomer layer a few
  millimetres thick, comparable to the 4.7 mm pitch, so neighbours respond strongly; a
  narrower spread also leaves too few taxels to average the noise (with 5 mN per-axis noise
  the refined force error at 0.2–2 N is ≈1.2 % at 0.5·pitch against ≈0.8 % at 0.75·pitch).
  The vendor publishes no figure, so σ is a learnable parameter: sim-real alignment fits it.
* ``ε = 0.025 N``: five standard deviations of 5 mN per-axis idle noise in ‖f_i‖ (χ²₃ tail
  ≈ 1.5·10⁻⁵ per taxel), so an idle whole hand (368 taxels) is reported inactive in > 99 % of
  frames. A hard threshold, kept fixed.
* ``λ = 0.01`` (dimensionless, as ``AᵀA`` is): shrinks the force by ``λ²/Σw_i² ≲ 0.03 %`` for a
  well-covered contact while keeping one- or two-taxel contacts well-posed. Learnable.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from .geometry import SensorArray
from .surface import DELTA_PER_PITCH, guard2, normalize, project_to_surface

__all__ = [
    "CoPModel", "CoPResult", "taxels_to_cop", "cop_to_taxels", "spread_model",
    "taxel_to_sensor", "sensor_to_taxel", "DEFAULT_SIGMA_PER_PITCH", "DEFAULT_EPS",
    "DEFAULT_LAM", "METHODS",
]

DEFAULT_SIGMA_PER_PITCH = 0.75
DEFAULT_EPS = 0.025
DEFAULT_LAM = 0.01
DEFAULT_ITERATIONS = 5
METHODS = ("paper", "refined")
_TINY_FORCE = 1e-12
CHUNK_FRAMES = 4096  # CPU batches above this are processed in chunks of this many frames
_FD_STEP = 1e-3  # finite-difference step of the refined Jacobian, in units of σ


@dataclass
class CoPResult:
    """CoP of one array per frame, sensor frame: ``force (..., 3)`` N, ``point (..., 3)`` m,
    ``normal (..., 3)`` the inward unit surface normal at the point, ``active (...)`` bool."""

    force: torch.Tensor
    point: torch.Tensor
    normal: torch.Tensor
    active: torch.Tensor

    def normal_force(self) -> torch.Tensor:
        """The surface-normal component ``(f·n) n`` of the force ``(..., 3)``."""
        return (self.force * self.normal).sum(-1, keepdim=True) * self.normal


# --- the model in both directions --------------------------------------------------------
def spread_model(point: torch.Tensor, positions: torch.Tensor, normals: torch.Tensor,
                 sigma: torch.Tensor, delta: float):
    """Spread weights ``w (..., N)``, blended directions ``b (..., N, 3)`` and the normal at the
    point ``n (..., 3)`` for points ``(..., 3)``; ``sigma`` broadcasts with the batch ``(...)``."""
    diff = positions - point.unsqueeze(-2)
    d2 = (diff * diff).sum(-1)
    inv_d = torch.rsqrt(d2 + guard2(delta))
    w = torch.exp(-d2 / (2.0 * sigma.unsqueeze(-1) ** 2))
    n = normalize((inv_d.unsqueeze(-1) * normals).sum(-2))
    v = diff * inv_d.unsqueeze(-1)
    wu = w.unsqueeze(-1)
    b = normalize(wu * normals + (1.0 - wu) * v)
    return w, b, n


def _apply_m(w, b, n, force):
    """``M_i f = w_i (b_i (n·f) + f − n (n·f))`` → ``(..., N, 3)``."""
    fn = (n * force).sum(-1, keepdim=True)
    tangential = force - n * fn
    return w.unsqueeze(-1) * (b * fn.unsqueeze(-2) + tangential.unsqueeze(-2))


def _normal_equations(w, b, n, mask, taxel_forces, lam):
    """``AᵀA + λ²I (..., 3, 3)`` and ``Aᵀb (..., 3)`` over the taxels where ``mask`` is 1.

    With ``s_i = b_i − n (n·b_i)`` and ``P = I − n nᵀ``:
    ``M_iᵀM_i = w_i² (‖b_i‖² n nᵀ + n s_iᵀ + s_i nᵀ + P)``, ``M_iᵀ f_i = w_i (n (b_i·f_i) + P f_i)``.
    """
    wa = w * mask
    wa2 = wa * wa
    nb = (b * n.unsqueeze(-2)).sum(-1)
    return _assemble(n, wa2.sum(-1), (wa2 * (b * b).sum(-1)).sum(-1), (wa2.unsqueeze(-1) * b).sum(-2),
                     (wa2 * nb).sum(-1), (wa * (b * taxel_forces).sum(-1)).sum(-1),
                     (wa.unsqueeze(-1) * taxel_forces).sum(-2), lam)


def _assemble(n, w2, wb2, wa2_b, wa2_nb, bf, wf, lam):
    """Normal equations from the weighted sums ``Σw_i²``, ``Σw_i²‖b_i‖²``, ``Σw_i² b_i``,
    ``Σw_i² (n·b_i)``, ``Σw_i (b_i·f_i)`` and ``Σw_i f_i`` (weights already masked)."""
    S = wa2_b - n * wa2_nb.unsqueeze(-1)
    eye = torch.eye(3, dtype=n.dtype, device=n.device)
    nn = n.unsqueeze(-1) * n.unsqueeze(-2)
    ns = n.unsqueeze(-1) * S.unsqueeze(-2)
    lam2 = (lam * lam).unsqueeze(-1).unsqueeze(-1)
    ata = wb2[..., None, None] * nn + ns + ns.transpose(-1, -2) + w2[..., None, None] * (eye - nn) + lam2 * eye
    atb = n * bf.unsqueeze(-1) + wf - n * (n * wf).sum(-1, keepdim=True)
    return ata, atb


def _wsum(weights: torch.Tensor, vecs: torch.Tensor) -> torch.Tensor:
    """``Σ_n weights[..., n] vecs[..., n, :]``; one matrix product when ``vecs`` is ``(N, 3)``."""
    if vecs.dim() == 2:
        return torch.matmul(weights, vecs)
    return (weights.unsqueeze(-1) * vecs).sum(-2)


def _dots(vecs: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """``vecs[..., n, :] · v[..., :]`` → ``(..., N)``; one matrix product for ``(N, 3)`` geometry."""
    if vecs.dim() == 2:
        return torch.matmul(v, vecs.transpose(0, 1))
    return (vecs * v.unsqueeze(-2)).sum(-1)


def _paper_system(point, positions, normals, forces, mask, sigma, delta, lam):
    """Normal at the point and the normal equations of the forward map, without any
    ``(..., N, 3, 3)`` or blended-direction tensor: every per-taxel vector product is reduced to
    a scalar first (``b_i = u_i / ‖u_i‖`` with ``u_i = w_i n_i + (1 − w_i) v_i``, and
    ``‖u_i‖² = w_i² + 2 w_i (1 − w_i) n_i·v_i + (1 − w_i)² ‖v_i‖²``), and sums over taxels of
    geometry terms are matrix products (``Σ c_i (p_i − p) = Σ c_i p_i − p Σ c_i``). Same numbers
    as :func:`spread_model` + :func:`_normal_equations` (tested); several times fewer passes."""
    diff = positions - point.unsqueeze(-2)
    d2 = (diff * diff).sum(-1)
    inv_d = torch.rsqrt(d2 + guard2(delta))
    n = normalize(_wsum(inv_d, normals))
    w = torch.exp(-d2 / (2.0 * sigma.unsqueeze(-1) ** 2))
    w1 = 1.0 - w
    nd = ((normals * positions).sum(-1) - _dots(normals, point)) * inv_d
    u2 = w * w + 2.0 * w * w1 * nd + w1 * w1 * d2 * inv_d * inv_d
    inv_u = torch.rsqrt(u2 + 1e-24)
    n_in = _dots(normals, n)
    d_n = _dots(positions, n) - (point * n).sum(-1, keepdim=True)
    nb = inv_u * (w * n_in + w1 * inv_d * d_n)
    wa = w * mask
    wa2 = wa * wa
    c1 = wa2 * inv_u * w
    c2 = wa2 * inv_u * w1 * inv_d
    wa2_b = _wsum(c1, normals) + _wsum(c2, positions) - point * c2.sum(-1, keepdim=True)
    nf = (normals * forces).sum(-1)
    df = (diff * forces).sum(-1)
    bf = (wa * inv_u * (w * nf + w1 * inv_d * df)).sum(-1)
    wf = torch.matmul(wa.unsqueeze(-2), forces).squeeze(-2)
    return n, _assemble(n, wa2.sum(-1), (wa2 * u2 * inv_u * inv_u).sum(-1), wa2_b, (wa2 * nb).sum(-1),
                        bf, wf, lam)


def _solve3(a: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    """Solve a batch of symmetric 3×3 systems by the adjugate: rows of A⁻¹ are ``a_j × a_k / det``."""
    a0, a1, a2 = a[..., 0, :], a[..., 1, :], a[..., 2, :]
    c0 = torch.linalg.cross(a1, a2)
    c1 = torch.linalg.cross(a2, a0)
    c2 = torch.linalg.cross(a0, a1)
    det = (a0 * c0).sum(-1, keepdim=True)
    adj_y = torch.stack([(c0 * y).sum(-1), (c1 * y).sum(-1), (c2 * y).sum(-1)], -1)
    return adj_y / det


def cop_to_taxels(force: torch.Tensor, point: torch.Tensor, positions: torch.Tensor,
                  normals: torch.Tensor, sigma, pitch: float) -> torch.Tensor:
    """Taxel forces ``f_i = M_i(p) f`` ``(..., N, 3)`` in the sensor frame for a contact
    force ``(..., 3)`` at a point ``(..., 3)``; geometry ``(..., N, 3)`` broadcasts."""
    sigma = _as_batch_param(sigma, force[..., 0])
    w, b, n = spread_model(point, positions, normals, sigma, DELTA_PER_PITCH * pitch)
    return _apply_m(w, b, n, force)


def taxels_to_cop(forces: torch.Tensor, positions: torch.Tensor, normals: torch.Tensor,
                  sigma, eps: float, lam, pitch, method: str = "paper",
                  normal_only: bool = False, valid: torch.Tensor | None = None,
                  iterations: int = DEFAULT_ITERATIONS,
                  shape_operators: torch.Tensor | None = None) -> CoPResult:
    """CoP of taxel forces ``(..., N, 3)`` (sensor frame); see the module docstring.

    ``valid (..., N)`` (bool, optional) marks taxels that report at all (masked or dead taxels
    are False): they are neither active nor part of the refined fit. ``normal_only`` returns
    ``(f·n) n`` as the force. ``sigma``, ``lam`` and ``pitch`` are floats or tensors that
    broadcast with the batch (one value per module when several arrays are stacked).
    ``shape_operators (..., N, 3, 3)`` describe the curvature of the
    taxel surface the refined point is kept on (``SensorArray.shape_operators``; ``None``: flat
    tangent planes).
    """
    if method not in METHODS:
        raise ValueError(f"method: expected one of {METHODS}, got {method!r}")
    sigma = _as_batch_param(sigma, forces[..., 0, 0])
    lam = _as_batch_param(lam, forces[..., 0, 0])
    pitch = _as_batch_param(pitch, forces[..., 0, 0]) if torch.is_tensor(pitch) else float(pitch)
    delta = DELTA_PER_PITCH * pitch
    fn2 = (forces * forces).sum(-1)
    active_taxel = fn2 > eps * eps
    valid_f = torch.ones_like(fn2) if valid is None else valid.to(forces.dtype).expand_as(fn2)
    if valid is not None:
        active_taxel = active_taxel & valid.expand_as(active_taxel)
    act = active_taxel.to(forces.dtype)
    active = active_taxel.any(-1)
    fnorm = torch.sqrt(fn2 + _TINY_FORCE ** 2)
    wt = fnorm * act
    tot = wt.sum(-1, keepdim=True)
    point = _wsum(wt, positions) / tot.clamp_min(_TINY_FORCE)

    if method == "paper":
        n, (ata, atb) = _paper_system(point, positions, normals, forces, act, sigma, delta, lam)
    else:
        surf = (positions, normals, _as_batch_param(pitch, forces[..., 0, 0]), shape_operators)
        # start at the most loaded taxel: robust to scattered activity, where the force-weighted
        # mean of far-apart taxels lands where no taxel is loaded
        peak = (fnorm * act).argmax(-1, keepdim=True)
        p0 = torch.take_along_dim(positions.expand(*fnorm.shape, 3), peak.unsqueeze(-1), -2).squeeze(-2)
        point = _gaussian_point(p0, positions, fnorm, act, sigma, surf)
        for _ in range(iterations):
            point = _gauss_newton_step(point, positions, normals, forces, valid_f, sigma, lam,
                                       delta, surf)
        w, b, n = spread_model(point, positions, normals, sigma, delta)
        ata, atb = _normal_equations(w, b, n, valid_f, forces, lam)
    force = _solve3(ata, atb)
    if normal_only:
        force = (force * n).sum(-1, keepdim=True) * n
    on = active.unsqueeze(-1).to(forces.dtype)
    return CoPResult(force=force * on, point=point * on, normal=n * on, active=active)


# --- the refined estimator ---------------------------------------------------------------
def _gaussian_point(p0, positions, fnorm, act, sigma, surf):
    """Closed-form point from ``log ‖f_i‖ = c − ‖u_i‖²/2 + u_i·x`` with ``u_i = (p_i − p0)/σ``,
    ``x = (p − p0)/σ`` (exact for a normal load): weighted least squares (weights ``‖f_i‖²``,
    the inverse variance of ``log ‖f_i‖``) with a small ridge on ``x``, step ≤ 1 pitch from the
    most loaded taxel ``p0``, then projected onto the taxel surface."""
    sig = sigma.unsqueeze(-1).unsqueeze(-1)
    u = (positions - p0.unsqueeze(-2)) / sig
    om = fnorm * fnorm * act
    y = torch.log(torch.where(act > 0, fnorm, torch.ones_like(fnorm))) + 0.5 * (u * u).sum(-1)
    x1 = torch.cat([torch.ones_like(u[..., :1]), u], -1)  # (..., N, 4)
    h = torch.einsum("...n,...ni,...nj->...ij", om, x1, x1)
    g = torch.einsum("...n,...n,...ni->...i", om, y, x1)
    ridge = torch.tensor([1e-9, 1e-3, 1e-3, 1e-3], dtype=p0.dtype, device=p0.device)
    h = h + (om.sum(-1)[..., None, None] + _TINY_FORCE) * torch.diag_embed(ridge.expand_as(g))
    x = torch.linalg.solve(h, g.unsqueeze(-1)).squeeze(-1)[..., 1:]
    x = _clamp_norm(x, surf[2] / sigma)
    return _keep_on_array(project_to_surface(p0 + sigma.unsqueeze(-1) * x, *surf), positions, surf[2])


def _gauss_newton_step(point, positions, normals, forces, valid, sigma, lam, delta, surf):
    """One joint Gauss–Newton step on ``r_i = M_i(p) f − f_i`` over (tangent step, force).

    Unknowns: ``α ∈ R²`` (tangent step in units of σ) and ``δf ∈ R³``; the Jacobian in ``α`` is
    the central difference of ``M(p) f`` along the two tangent directions. Returns the new
    point, moved back onto the surface (one projection step; the steps shrink as it converges),
    step ≤ 1 pitch.
    """
    w, b, n = spread_model(point, positions, normals, sigma, delta)
    ata, atb = _normal_equations(w, b, n, valid, forces, lam)
    force = _solve3(ata, atb)
    t1, t2 = _tangent_basis(n)
    sig = sigma.unsqueeze(-1)
    # central differences of M(p) f along σ·t1, σ·t2 in one batched evaluation (forward-mode AD
    # is exact too, but ~50x slower per call in eager PyTorch); relative error ~1e-6
    h = _FD_STEP
    probes = torch.stack([point + h * sig * t1, point - h * sig * t1,
                          point + h * sig * t2, point - h * sig * t2, point])
    ww, bb, nn = spread_model(probes, positions, normals, sigma, delta)
    out = _apply_m(ww, bb, nn, force)
    pred = out[4]
    j1 = (out[0] - out[1]) / (2 * h)
    j2 = (out[2] - out[3]) / (2 * h)
    vm = valid.unsqueeze(-1)
    r = (pred - forces) * vm
    j1, j2 = j1 * vm, j2 * vm
    jp = torch.stack([j1, j2], -1)  # (..., N, 3, 2)
    h_pp = torch.einsum("...nka,...nkb->...ab", jp, jp)
    # A-columns: Σ M_iᵀ J_a,i = Σ w_i (n (b_i·J) + P J)
    wj = w.unsqueeze(-1).unsqueeze(-1) * jp * vm.unsqueeze(-1)
    bj = (b.unsqueeze(-1) * wj).sum(-2).sum(-2)  # (..., 2)
    sj = wj.sum(-3)  # (..., 3, 2)
    nj = (n.unsqueeze(-1) * sj).sum(-2)  # (..., 2)
    h_fp = n.unsqueeze(-1) * bj.unsqueeze(-2) + sj - n.unsqueeze(-1) * nj.unsqueeze(-2)  # (..., 3, 2)
    g_p = torch.einsum("...nka,...nk->...a", jp, r)
    ata_r, atb_r = _normal_equations(w, b, n, valid, r, torch.zeros_like(lam))
    h = torch.cat([torch.cat([h_pp, h_fp.transpose(-1, -2)], -1), torch.cat([h_fp, ata], -1)], -2)
    g = torch.cat([g_p, atb_r + (lam * lam).unsqueeze(-1) * force], -1)
    scale = torch.diagonal(h_pp, dim1=-2, dim2=-1).sum(-1)  # ∝ load², so the step is scale-free
    damp = torch.tensor([1.0, 1.0, 0.0, 0.0, 0.0], dtype=h.dtype, device=h.device)
    h = h + (1e-6 * scale + 1e-20)[..., None, None] * torch.diag_embed(damp.expand_as(g))
    step = -torch.linalg.solve(h, g.unsqueeze(-1)).squeeze(-1)[..., :2]
    step = _clamp_norm(step, surf[2] / sigma)
    new = point + sig * (step[..., :1] * t1 + step[..., 1:] * t2)
    return _keep_on_array(project_to_surface(new, *surf, iterations=1), positions, surf[2])


def _keep_on_array(point, positions, pitch, reach: float = 1.0):
    """Pull points back to within ``reach · pitch`` of their nearest taxel.

    The covered area of an array lies within about one pitch of a taxel; beyond it the model
    can explain idle noise by a large force far off the edge (measured before this guard: a
    single 26 mN noise reading on an edge taxel grew into a 1.2 N contact 8 mm outside the
    patch)."""
    diff = point.unsqueeze(-2) - positions
    d2 = (diff * diff).sum(-1)
    near = d2.argmin(-1, keepdim=True)
    p_near = torch.take_along_dim(positions.expand(*d2.shape, 3), near.unsqueeze(-1), -2).squeeze(-2)
    off = point - p_near
    limit = reach * pitch * torch.ones_like(off[..., 0])
    return p_near + _clamp_norm(off, limit)


def _tangent_basis(n: torch.Tensor):
    """Two unit vectors spanning the plane ⟂ n (any basis: the step does not depend on it)."""
    ex = torch.zeros_like(n)
    ex[..., 0] = 1.0
    ey = torch.zeros_like(n)
    ey[..., 1] = 1.0
    ref = torch.where((n[..., :1].abs() < 0.9), ex, ey)
    t1 = normalize(ref - n * (n * ref).sum(-1, keepdim=True))
    t2 = torch.linalg.cross(n, t1)
    return t1, t2


def _clamp_norm(x: torch.Tensor, limit: torch.Tensor) -> torch.Tensor:
    """Scale vectors ``(..., k)`` down to norm ≤ ``limit (...)``."""
    norm = torch.sqrt((x * x).sum(-1, keepdim=True) + 1e-30)
    return x * torch.clamp(limit.unsqueeze(-1) / norm, max=1.0)


def _as_batch_param(value, like: torch.Tensor) -> torch.Tensor:
    t = torch.as_tensor(value, dtype=like.dtype, device=like.device)
    return t.expand(torch.broadcast_shapes(t.shape, like.shape))


# --- frames ------------------------------------------------------------------------------
def taxel_to_sensor(forces_t: torch.Tensor, rotations: torch.Tensor) -> torch.Tensor:
    """Taxel forces from each taxel's frame to the sensor frame: ``f_S = R_i f_T``.
    ``forces_t (..., N, 3)``, ``rotations (N, 3, 3)`` (or broadcastable)."""
    return torch.einsum("...nij,...nj->...ni", rotations.to(forces_t), forces_t)


def sensor_to_taxel(forces_s: torch.Tensor, rotations: torch.Tensor) -> torch.Tensor:
    """Inverse of :func:`taxel_to_sensor`: ``f_T = R_iᵀ f_S`` (what raw hardware reports)."""
    return torch.einsum("...nji,...nj->...ni", rotations.to(forces_s), forces_s)


# --- the module --------------------------------------------------------------------------
class CoPModel(torch.nn.Module):
    """The taxel↔CoP mapping of one :class:`SensorArray`, with learnable ``σ`` and ``λ``.

    Args:
        array: the taxel geometry.
        sigma: spread ``σ`` in metres (default ``0.75 · pitch``); must be > 0.
        eps: activity threshold ``ε`` on ‖f_i‖ in newtons (default 0.025); fixed, ≥ 0.
        lam: Tikhonov ``λ`` (dimensionless, default 0.01); ≥ 0.
        method: ``"paper"`` (the paper's estimator) or ``"refined"`` (unbiased ML fit).
        normal_only: report only the surface-normal component of the force.
        iterations: Gauss–Newton steps of the refined method.
        learnable: make ``σ`` (as ``log σ``) and ``λ`` trainable parameters.

    Shapes: ``taxels_to_cop(forces (..., N, 3))`` and ``cop_to_taxels(force (..., 3),
    point (..., 3)) → (..., N, 3)``; any leading batch shape, float32 or float64, any device.
    """

    def __init__(self, array: SensorArray, sigma: float | None = None, eps: float | None = None,
                 lam: float | None = None, method: str = "paper", normal_only: bool = False,
                 iterations: int = DEFAULT_ITERATIONS, learnable: bool = True):
        super().__init__()
        if not isinstance(array, SensorArray):
            raise ValueError(f"array: expected a SensorArray, got {type(array).__name__}")
        sigma = DEFAULT_SIGMA_PER_PITCH * array.pitch if sigma is None else float(sigma)
        eps = DEFAULT_EPS if eps is None else float(eps)
        lam = DEFAULT_LAM if lam is None else float(lam)
        if not sigma > 0 or sigma != sigma or sigma == float("inf"):
            raise ValueError(f"sigma: expected a positive spread in metres, got {sigma}")
        if not eps >= 0 or eps == float("inf"):
            raise ValueError(f"eps: expected a finite threshold >= 0 N, got {eps}")
        if not lam >= 0 or lam == float("inf"):
            raise ValueError(f"lam: expected a finite regularisation >= 0, got {lam}")
        if method not in METHODS:
            raise ValueError(f"method: expected one of {METHODS}, got {method!r}")
        if int(iterations) < 0:
            raise ValueError(f"iterations: expected >= 0, got {iterations}")
        self.array = array
        self.method = method
        self.normal_only = bool(normal_only)
        self.iterations = int(iterations)
        self.eps = eps
        log_sigma = torch.tensor(sigma, dtype=torch.float64).log()
        lam_t = torch.tensor(lam, dtype=torch.float64)
        if learnable:
            self.log_sigma = torch.nn.Parameter(log_sigma)
            self.lam = torch.nn.Parameter(lam_t)
        else:
            self.register_buffer("log_sigma", log_sigma)
            self.register_buffer("lam", lam_t)

    @property
    def sigma(self) -> torch.Tensor:
        return self.log_sigma.exp()

    @property
    def num_taxels(self) -> int:
        return self.array.num_taxels

    def taxels_to_cop(self, forces: torch.Tensor, valid: torch.Tensor | None = None) -> CoPResult:
        """CoP ``(force, point, normal, active)`` of taxel forces ``(..., N, 3)`` in ``S``."""
        _check_tensor("forces", forces, (self.num_taxels, 3))
        if valid is not None and (valid.dtype != torch.bool or valid.shape[-1:] != (self.num_taxels,)):
            raise ValueError(f"valid: expected a bool tensor (..., {self.num_taxels}), "
                             f"got {valid.dtype} {tuple(valid.shape)}")
        pos, nrm, shape = self.array.surface(forces.dtype, forces.device)
        sigma, lam = self.sigma.to(forces), self.lam.abs().to(forces)
        batch = forces.shape[:-2]
        frames = forces[..., 0, 0].numel()
        if frames <= CHUNK_FRAMES or forces.device.type != "cpu":
            return taxels_to_cop(forces, pos, nrm, sigma, self.eps, lam, self.array.pitch, self.method,
                                 self.normal_only, valid, self.iterations, shape)
        # large CPU batches in cache-sized chunks (same numbers, ~1.5-2x faster)
        flat = forces.reshape(frames, self.num_taxels, 3)
        vflat = None if valid is None else valid.expand(*batch, self.num_taxels).reshape(frames, -1)
        parts = [taxels_to_cop(flat[i:i + CHUNK_FRAMES], pos, nrm, sigma, self.eps, lam, self.array.pitch,
                               self.method, self.normal_only,
                               None if vflat is None else vflat[i:i + CHUNK_FRAMES], self.iterations, shape)
                 for i in range(0, frames, CHUNK_FRAMES)]
        return CoPResult(*(torch.cat([getattr(p, k) for p in parts]).reshape(*batch, *getattr(parts[0], k).shape[1:])
                           for k in ("force", "point", "normal", "active")))

    forward = taxels_to_cop

    def cop_to_taxels(self, force: torch.Tensor, point: torch.Tensor) -> torch.Tensor:
        """Taxel forces ``(..., N, 3)`` in ``S`` produced by ``force (..., 3)`` at ``point (..., 3)``."""
        _check_tensor("force", force, (3,))
        _check_tensor("point", point, (3,))
        if force.shape[:-1] != point.shape[:-1]:
            raise ValueError(f"force and point: batch shapes differ, {tuple(force.shape)} vs "
                             f"{tuple(point.shape)}")
        if point.dtype != force.dtype:
            raise ValueError(f"point: expected dtype {force.dtype} like force, got {point.dtype}")
        pos, nrm = self.array.geometry(force.dtype, force.device)
        return cop_to_taxels(force, point, pos, nrm, self.sigma.to(force), self.array.pitch)

    def extra_repr(self) -> str:
        return (f"array={self.array.name!r}, N={self.num_taxels}, method={self.method!r}, "
                f"sigma={float(self.sigma):.3g} m, eps={self.eps:.3g} N, lam={float(self.lam):.3g}, "
                f"normal_only={self.normal_only}")


def _check_tensor(name: str, x, tail: tuple[int, ...], finite: bool = True) -> None:
    if not isinstance(x, torch.Tensor):
        raise ValueError(f"{name}: expected a torch.Tensor, got {type(x).__name__}")
    if not x.is_floating_point():
        raise ValueError(f"{name}: expected a floating-point tensor, got {x.dtype}")
    if x.dim() < len(tail) or tuple(x.shape[x.dim() - len(tail):]) != tail:
        want = ", ".join(str(t) for t in tail)
        raise ValueError(f"{name}: expected shape (..., {want}), got {tuple(x.shape)}")
    # one reduction instead of an element-wise pass; NaN and ±Inf propagate into the sum
    if finite and x.numel() and not bool(torch.isfinite(x.sum())) and not bool(torch.isfinite(x).all()):
        raise ValueError(f"{name}: contains NaN or Inf")
