"""The paper's action pipeline: policy output → joint position targets (sim and hardware).

For a policy action ``a_t ∈ R^16`` (hardware joint order), with scale ``s`` (0.03 insertion,
0.05 balancing), smoothing ``α`` (0.5) and joint limits ``[q_lo, q_hi]`` (rad):

    u_t  = s · clip(a_t, −1, 1)                      scaled increment (rad)
    Δ_t  = α · u_t + (1 − α) · Δ_{t−1}               EMA of the increments
    q*_t = clamp(q*_{t−1} + Δ_t, q_lo, q_hi)         new joint targets (rad)

The PD servo then tracks ``q*_t``: ``τ = kp (q*_t − q) − kv q̇`` (gains per task, set through
:mod:`copskin.robot.dynamics`). :func:`apply_actions` is pure (no hidden state) so the hardware
loop reuses it: it keeps ``(q*, Δ)`` itself and feeds them back. At an episode start
``q*`` is the reset pose and ``Δ = 0``.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

__all__ = ["ActionConfig", "apply_actions"]


@dataclass
class ActionConfig:
    """Parameters of :func:`apply_actions` (also written into an exported policy's sidecar).

    scale: rad per unit action; alpha: EMA weight of the new increment in (0, 1]."""

    scale: float = 0.05
    alpha: float = 0.5

    def validate(self) -> None:
        if not self.scale > 0:
            raise ValueError(f"ActionConfig scale: expected a positive increment scale (rad), got {self.scale}")
        if not 0 < self.alpha <= 1:
            raise ValueError(f"ActionConfig alpha: expected an EMA weight in (0, 1], got {self.alpha}")


def apply_actions(actions: torch.Tensor, prev_targets: torch.Tensor, prev_increment: torch.Tensor,
                  lower: torch.Tensor, upper: torch.Tensor, scale: float = 0.05,
                  alpha: float = 0.5) -> tuple[torch.Tensor, torch.Tensor]:
    """One step of the pipeline (module docstring). All tensors ``(..., J)``; ``lower``/``upper``
    broadcast. Returns ``(targets q*_t, increment Δ_t)``. Raises on non-finite actions."""
    if actions.shape != prev_targets.shape or actions.shape != prev_increment.shape:
        raise ValueError(f"apply_actions actions: expected the shape of the targets {tuple(prev_targets.shape)} "
                         f"and increments {tuple(prev_increment.shape)}, got {tuple(actions.shape)}")
    if not bool(torch.isfinite(actions).all()):
        raise ValueError("apply_actions actions: expected finite values (got NaN or Inf)")
    u = scale * actions.clamp(-1.0, 1.0)
    inc = alpha * u + (1.0 - alpha) * prev_increment
    targets = torch.minimum(torch.maximum(prev_targets + inc, lower), upper)
    return targets, inc
