"""Sim–real alignment of the taxel→CoP mapping: fit σ and λ from paired data.

Paired data of one module: taxel readings in its sensor frame ``f_i (T, N, 3)`` (hardware, or
a sensor model) and the CoP of the *same* contacts on the other side (``force (T, 3)``,
``point (T, 3)`` in ``S``: the simulator's netforce sensor, or ground truth). The mapping
``CoPModel(array, σ, ε, λ)`` is fitted by Adam on ``log σ`` and ``λ`` (ε is a hard threshold,
kept fixed: paper_spec "Decisions") to minimise

    mean_t ‖f̂_t − f_t‖² / F̄²  +  w_p · mean_t ‖p̂_t − p_t‖² / pitch²

(``F̄`` the RMS force; ``f̂`` the surface-normal part only with ``normal_only``, as the
observations use it). Reported per module: force RMSE (N) and point RMSE (m) before and
after, for the chosen component (normal-only or full 3D).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from copskin.tactile.cop import CoPModel
from copskin.tactile.geometry import SensorArray

__all__ = ["AlignmentResult", "align_mapping"]


@dataclass
class AlignmentResult:
    """Fitted ``sigma`` (m), ``lam``, the fixed ``eps`` (N), and RMSEs before/after:
    ``force_rmse`` (N), ``point_rmse`` (m); ``normal_only`` says which force was compared."""

    module: str
    sigma: float
    lam: float
    eps: float
    normal_only: bool
    force_rmse_before: float
    force_rmse_after: float
    point_rmse_before: float
    point_rmse_after: float
    loss: list


def _errors(model: CoPModel, forces, force, point, normal_only):
    res = model.taxels_to_cop(forces)
    f = res.normal_force() if normal_only else res.force
    target = force
    if normal_only:
        target = (force * res.normal).sum(-1, keepdim=True) * res.normal
    return f - target, res.point - point


def align_mapping(array: SensorArray, forces_s: torch.Tensor, force: torch.Tensor, point: torch.Tensor, *,
                  normal_only: bool = False, method: str = "paper", steps: int = 200, lr: float = 0.05,
                  point_weight: float = 1.0, sigma: float | None = None, lam: float | None = None,
                  eps: float | None = None) -> AlignmentResult:
    """Fit σ, λ of the mapping to paired data (see the module docstring); contacts only (rows
    with ``‖force‖ > 0``)."""
    for name, x, tail in (("forces_s", forces_s, (array.num_taxels, 3)), ("force", force, (3,)), ("point", point, (3,))):
        if not isinstance(x, torch.Tensor) or tuple(x.shape[1:]) != tail:
            raise ValueError(f"align_mapping {name}: expected a tensor (T, {', '.join(map(str, tail))}), "
                             f"got {getattr(x, 'shape', type(x))}")
        if not bool(torch.isfinite(x).all()):
            raise ValueError(f"align_mapping {name}: contains NaN or Inf")
    if not (forces_s.shape[0] == force.shape[0] == point.shape[0]):
        raise ValueError("align_mapping: forces_s, force and point must have the same number of rows")
    keep = force.norm(dim=-1) > 0
    if int(keep.sum()) < 3:
        raise ValueError(f"align_mapping: {int(keep.sum())} contact rows; need at least 3")
    forces_s, force, point = forces_s[keep].double(), force[keep].double(), point[keep].double()
    model = CoPModel(array, sigma=sigma, lam=lam, eps=eps, method=method, normal_only=False, learnable=True)
    scale_f = float(force.pow(2).sum(-1).mean().sqrt())
    opt = torch.optim.Adam([model.log_sigma, model.lam], lr=lr)

    def rmse():
        with torch.no_grad():
            ef, ep = _errors(model, forces_s, force, point, normal_only)
            return float(ef.pow(2).sum(-1).mean().sqrt()), float(ep.pow(2).sum(-1).mean().sqrt())

    f0, p0 = rmse()
    losses = []
    for _ in range(int(steps)):
        opt.zero_grad()
        ef, ep = _errors(model, forces_s, force, point, normal_only)
        loss = ef.pow(2).sum(-1).mean() / scale_f ** 2 + point_weight * ep.pow(2).sum(-1).mean() / array.pitch ** 2
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    f1, p1 = rmse()
    return AlignmentResult(array.name, float(model.sigma.detach()), float(model.lam.detach().abs()), model.eps,
                           bool(normal_only), f0, f1, p0, p1, losses)
