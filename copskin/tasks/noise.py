"""Observation noise of the paper's randomization table (all drawn fresh every control step).

* joints: ``q̃ = q + U(−j, j)`` per joint, ``j = 0.1`` rad;
* force vector, with probability ``p_f = 0.2`` per module and step: rotate ``f`` by a random
  rotation of angle ``U(−r, r)`` (``r = 0.1`` rad) about a uniformly random axis, and scale
  its magnitude by ``U(m_lo, m_hi) = U(0.9, 1.1)``;
* contact position, with probability ``p_p = 0.2`` per module and step: ``p̃ = p + U(−c, c)``
  per axis, ``c = 0.1 cm = 0.001`` m.

Only modules in contact (``active``) get force/position noise, so an idle module stays exactly
zero (DESIGN: no contact is ``f = p = 0``). Shapes: ``force``/``point`` ``(N, M, 3)``,
``active`` ``(N, M)``; every function takes a ``torch.Generator``.
"""

from __future__ import annotations

from dataclasses import dataclass

import roma
import torch

__all__ = ["NoiseConfig", "joint_noise", "contact_noise", "scaled_noise"]


@dataclass
class NoiseConfig:
    """Noise magnitudes (SI units); ``enabled=False`` turns every term off."""

    enabled: bool = True
    joint: float = 0.1               # rad, half-width of the uniform joint noise
    force_prob: float = 0.2          # probability per module and step
    force_rotation: float = 0.1      # rad, half-width of the rotation angle
    force_scale: tuple[float, float] = (0.9, 1.1)
    point_prob: float = 0.2          # probability per module and step
    point: float = 0.001             # m (0.1 cm), half-width per axis

    def validate(self) -> None:
        for k in ("joint", "force_rotation", "point"):
            if not getattr(self, k) >= 0:
                raise ValueError(f"NoiseConfig {k}: expected >= 0, got {getattr(self, k)}")
        for k in ("force_prob", "point_prob"):
            if not 0 <= getattr(self, k) <= 1:
                raise ValueError(f"NoiseConfig {k}: expected a probability in [0, 1], got {getattr(self, k)}")
        lo, hi = self.force_scale
        if not 0 < lo <= hi:
            raise ValueError(f"NoiseConfig force_scale: expected 0 < lo <= hi, got {self.force_scale}")


def _uniform(shape, lo, hi, gen, dtype) -> torch.Tensor:
    return lo + (hi - lo) * torch.rand(shape, generator=gen, dtype=dtype)


def scaled_noise(cfg: NoiseConfig, level: float) -> NoiseConfig:
    """``cfg`` with every magnitude scaled by ``level ∈ [0, 1]`` (a curriculum's difficulty):
    joint and position half-widths and the rotation angle × level, the magnitude factor's range
    shrunk towards 1; the probabilities stay. ``level`` 1 returns ``cfg`` itself."""
    import dataclasses

    if not 0.0 <= level <= 1.0:
        raise ValueError(f"scaled_noise level: expected a difficulty in [0, 1], got {level}")
    if level == 1.0:
        return cfg
    lo, hi = cfg.force_scale
    return dataclasses.replace(cfg, joint=cfg.joint * level, force_rotation=cfg.force_rotation * level,
                               point=cfg.point * level,
                               force_scale=(1.0 + (lo - 1.0) * level, 1.0 + (hi - 1.0) * level))


def joint_noise(q: torch.Tensor, cfg: NoiseConfig, gen: torch.Generator) -> torch.Tensor:
    """``q + U(−joint, joint)`` elementwise."""
    if not cfg.enabled or cfg.joint == 0:
        return q
    return q + _uniform(q.shape, -cfg.joint, cfg.joint, gen, q.dtype)


def contact_noise(force: torch.Tensor, point: torch.Tensor, active: torch.Tensor, cfg: NoiseConfig,
                  gen: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
    """Noisy ``(force, point)`` (see the module docstring); inputs are not modified."""
    if not cfg.enabled:
        return force, point
    dt = force.dtype
    shape = active.shape
    hit_f = (torch.rand(shape, generator=gen, dtype=dt) < cfg.force_prob) & active
    axis = torch.randn((*shape, 3), generator=gen, dtype=dt)
    axis = axis / axis.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    angle = _uniform(shape, -cfg.force_rotation, cfg.force_rotation, gen, dt)
    rot = roma.rotvec_to_rotmat(axis * angle.unsqueeze(-1))
    scale = _uniform(shape, cfg.force_scale[0], cfg.force_scale[1], gen, dt)
    f_noisy = torch.einsum("...ij,...j->...i", rot, force) * scale.unsqueeze(-1)
    force = torch.where(hit_f.unsqueeze(-1), f_noisy, force)
    hit_p = (torch.rand(shape, generator=gen, dtype=dt) < cfg.point_prob) & active
    dp = _uniform((*shape, 3), -cfg.point, cfg.point, gen, dt)
    point = torch.where(hit_p.unsqueeze(-1), point + dp, point)
    return force, point
