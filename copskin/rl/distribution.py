"""rsl-rl's Gaussian action distribution with a scaled initial output layer.

:class:`ScaledGaussian` is rsl-rl 5.x's ``GaussianDistribution`` (state-independent std) whose
MLP output layer starts at ``output_gain ×`` its default weights and zero bias, so the initial
policy's mean action is ≈ 0 (Andrychowicz et al. 2021, "What matters in on-policy RL", found a
0.01 scale among the most important PPO choices). On this project's tasks the actions are
increments of the joint targets: a randomly initialised mean of magnitude ~0.5 drifts every
target by ~0.025 rad per control step, and the untrained policy is then far worse than holding
still (balance, easy variant: 0.75 s against 1.35 s for zero action).
"""

from __future__ import annotations

import torch
from rsl_rl.modules.distribution import GaussianDistribution

__all__ = ["ScaledGaussian"]


class ScaledGaussian(GaussianDistribution):
    """``GaussianDistribution`` + ``output_gain`` (0 < gain ≤ 1) on the MLP's last linear layer."""

    def __init__(self, output_dim: int, output_gain: float = 0.01, **kw) -> None:
        if not 0.0 < float(output_gain) <= 1.0:
            raise ValueError(f"ScaledGaussian output_gain: expected 0 < gain <= 1, got {output_gain}")
        super().__init__(output_dim, **kw)
        self.output_gain = float(output_gain)

    def init_mlp_weights(self, mlp: torch.nn.Module) -> None:
        super().init_mlp_weights(mlp)
        last = [m for m in mlp.modules() if isinstance(m, torch.nn.Linear)][-1]
        with torch.no_grad():
            last.weight.mul_(self.output_gain)
            if last.bias is not None:
                last.bias.zero_()
