"""DAgger with a teacher-action mixture and clipped labels, on rsl-rl's ``Distillation``.

rsl-rl's ``Distillation`` always executes the student and regresses it onto the teacher's raw
output. On ball balancing a fresh student drops the ball within a second, so most labels come
from states where the ball is already lost and the teacher's output is saturated far beyond the
action bounds (|a| up to ≈ 4 where the environment clips to 1): the behaviour loss stalls at
≈ 0.4 while the teacher's own actions have a variance of 0.03 (measured, docs/results.md).

:class:`MixedDistillation` changes two things, DAgger as Ross et al. (2011) state it:

* at each step, each environment executes the teacher's action with probability ``β_k``, the
  student's otherwise; ``β_k = max(0, beta · (1 − k / beta_updates))`` falls linearly over the
  first ``beta_updates`` updates ``k`` (``beta = 0`` is rsl-rl's plain student rollout);
* the labels are the teacher's actions clipped to the action bounds ``[−clip, clip]`` (what the
  environment executes), when ``clip > 0``.

Everything else (storage, truncated backpropagation through the GRU, checkpoints) is rsl-rl's.
Select it with ``algorithm.class_name = "copskin.rl.distillation:MixedDistillation"`` (the
run config's ``distill.mix_beta`` does this, :class:`~copskin.rl.config.DistillConfig`).
"""

from __future__ import annotations

import torch
from rsl_rl.algorithms import Distillation

__all__ = ["MixedDistillation", "beta_at"]


def beta_at(update: int, beta: float, beta_updates: int) -> float:
    """``max(0, beta · (1 − update / beta_updates))``; ``beta`` when ``beta_updates`` is 0."""
    if beta_updates <= 0:
        return float(beta)
    return float(max(0.0, beta * (1.0 - update / beta_updates)))


class MixedDistillation(Distillation):
    """rsl-rl ``Distillation`` with a β-mixture of executed actions and clipped labels (module
    docstring). Extra arguments: ``mix_beta`` (β at update 0), ``mix_updates`` (updates until
    β = 0), ``label_clip`` (the action bound; 0 keeps raw labels), ``mix_seed``."""

    def __init__(self, *args, mix_beta: float = 1.0, mix_updates: int = 50, label_clip: float = 1.0,
                 mix_seed: int = 0, **kwargs):
        super().__init__(*args, **kwargs)
        if not (0.0 <= mix_beta <= 1.0) or mix_updates < 0 or label_clip < 0:
            raise ValueError(f"MixedDistillation mix_beta/mix_updates/label_clip: expected β in [0, 1], updates >= 0, "
                             f"clip >= 0, got {mix_beta}, {mix_updates}, {label_clip}")
        self.mix_beta, self.mix_updates, self.label_clip = float(mix_beta), int(mix_updates), float(label_clip)
        self._gen = torch.Generator(device=self.device).manual_seed(int(mix_seed))

    @property
    def beta(self) -> float:
        return beta_at(self.num_updates, self.mix_beta, self.mix_updates)

    def act(self, obs):
        student = self.student(obs, stochastic_output=True).detach()
        teacher = self.teacher(obs).detach()
        if self.label_clip > 0:
            teacher = teacher.clamp(-self.label_clip, self.label_clip)
        self.transition.actions = student
        self.transition.privileged_actions = teacher
        self.transition.observations = obs
        b = self.beta
        if b <= 0:
            return student
        use = torch.rand(student.shape[0], 1, generator=self._gen, device=student.device) < b
        return torch.where(use, teacher, student)

    def update(self) -> dict[str, float]:
        beta = self.beta
        out = super().update()
        out["beta"] = beta
        return out
