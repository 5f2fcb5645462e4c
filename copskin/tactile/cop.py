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

Where the pieces live: the forward model and its normal equations in :mod:`.spread`, the
refined estimator's steps in :mod:`.refined`; this module holds the two public directions,
:class:`CoPModel` and the frame changes.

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
from .refined import gauss_newton_step, gaussian_point
from .spread import (TINY_FORCE, apply_m, as_batch_param, normal_equations, paper_system, solve3, spread_model,
                     weighted_sum)
from .surface import DELTA_PER_PITCH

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
CHUNK_FRAMES = 4096  # CPU batches above this are processed in chunks of this many frames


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
def cop_to_taxels(force: torch.Tensor, point: torch.Tensor, positions: torch.Tensor,
                  normals: torch.Tensor, sigma, pitch: float) -> torch.Tensor:
    """Taxel forces ``f_i = M_i(p) f`` ``(..., N, 3)`` in the sensor frame for a contact
    force ``(..., 3)`` at a point ``(..., 3)``; geometry ``(..., N, 3)`` broadcasts."""
    sigma = as_batch_param(sigma, force[..., 0])
    w, b, n = spread_model(point, positions, normals, sigma, DELTA_PER_PITCH * pitch)
    return apply_m(w, b, n, force)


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
    sigma = as_batch_param(sigma, forces[..., 0, 0])
    lam = as_batch_param(lam, forces[..., 0, 0])
    pitch = as_batch_param(pitch, forces[..., 0, 0]) if torch.is_tensor(pitch) else float(pitch)
    delta = DELTA_PER_PITCH * pitch
    fn2 = (forces * forces).sum(-1)
    active_taxel = fn2 > eps * eps
    valid_f = torch.ones_like(fn2) if valid is None else valid.to(forces.dtype).expand_as(fn2)
    if valid is not None:
        active_taxel = active_taxel & valid.expand_as(active_taxel)
    act = active_taxel.to(forces.dtype)
    active = active_taxel.any(-1)
    fnorm = torch.sqrt(fn2 + TINY_FORCE ** 2)
    wt = fnorm * act
    tot = wt.sum(-1, keepdim=True)
    point = weighted_sum(wt, positions) / tot.clamp_min(TINY_FORCE)

    if method == "paper":
        n, (ata, atb) = paper_system(point, positions, normals, forces, act, sigma, delta, lam)
    else:
        surf = (positions, normals, as_batch_param(pitch, forces[..., 0, 0]), shape_operators)
        # start at the most loaded taxel: robust to scattered activity, where the force-weighted
        # mean of far-apart taxels lands where no taxel is loaded
        peak = (fnorm * act).argmax(-1, keepdim=True)
        p0 = torch.take_along_dim(positions.expand(*fnorm.shape, 3), peak.unsqueeze(-1), -2).squeeze(-2)
        point = gaussian_point(p0, positions, fnorm, act, sigma, surf)
        for _ in range(iterations):
            point = gauss_newton_step(point, positions, normals, forces, valid_f, sigma, lam,
                                       delta, surf)
        w, b, n = spread_model(point, positions, normals, sigma, delta)
        ata, atb = normal_equations(w, b, n, valid_f, forces, lam)
    force = solve3(ata, atb)
    if normal_only:
        force = (force * n).sum(-1, keepdim=True) * n
    on = active.unsqueeze(-1).to(forces.dtype)
    return CoPResult(force=force * on, point=point * on, normal=n * on, active=active)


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
