"""Observation delays as ring buffers, one delay per environment, in control steps.

A :class:`DelayBuffer` keeps the last ``L = max_delay + 1`` frames ``(N, L, ...)`` of a signal.
After ``push(x_t)``, ``get()`` returns ``x_{t − d_e}`` for each environment ``e`` with its
delay ``d_e ∈ {0, .., max_delay}`` steps. ``reset(ids, x)`` fills every slot of those
environments with ``x`` (an episode starts with a constant history: no frame of the previous
episode leaks into the new one).

Delays in seconds become steps by rounding to the nearest control period
(:func:`delay_steps`): at 20 Hz the paper's joint delay 0.05 s is 1 step and its contact delay
U(0.05, 0.1) s becomes 1 or 2 steps (each with probability ½).
"""

from __future__ import annotations

import math

import torch

__all__ = ["DelayBuffer", "delay_steps"]


def delay_steps(seconds: torch.Tensor | float, control_dt: float) -> torch.Tensor:
    """``round(seconds / control_dt)`` as int64 (ties round half up)."""
    if not control_dt > 0:
        raise ValueError(f"delay_steps control_dt: expected a positive control period (s), got {control_dt}")
    s = torch.as_tensor(seconds, dtype=torch.float64)
    if bool((s < 0).any()) or not bool(torch.isfinite(s).all()):
        raise ValueError("delay_steps seconds: expected finite delays >= 0 s")
    return torch.floor(s / control_dt + 0.5 + 1e-9).to(torch.int64)


class DelayBuffer:
    """Ring buffer of ``num_envs`` signals of shape ``shape`` delayed by ``delays (N,)`` steps."""

    def __init__(self, num_envs: int, shape: tuple[int, ...], max_delay: int, dtype=torch.float64):
        if max_delay < 0:
            raise ValueError(f"DelayBuffer max_delay: expected >= 0 steps, got {max_delay}")
        self.num_envs = int(num_envs)
        self.length = int(max_delay) + 1
        self.buf = torch.zeros((self.num_envs, self.length, *shape), dtype=dtype)
        self.head = 0  # slot of the newest frame
        self.delays = torch.zeros(self.num_envs, dtype=torch.int64)
        self._rows = torch.arange(self.num_envs)

    def set_delays(self, delays: torch.Tensor, ids: torch.Tensor | None = None) -> None:
        d = torch.as_tensor(delays, dtype=torch.int64)
        if bool((d < 0).any()) or bool((d >= self.length).any()):
            raise ValueError(f"DelayBuffer delays: expected steps in [0, {self.length - 1}], got {d.tolist()}")
        if ids is None:
            self.delays[:] = d
        else:
            self.delays[ids] = d

    def push(self, x: torch.Tensor) -> None:
        """Append the newest frame ``x (N, *shape)``."""
        self.head = (self.head + 1) % self.length
        self.buf[:, self.head] = x

    def reset(self, ids: torch.Tensor, x: torch.Tensor) -> None:
        """Fill every slot of environments ``ids`` with ``x (len(ids), *shape)``."""
        self.buf[ids] = x.unsqueeze(1).to(self.buf.dtype)

    def get(self) -> torch.Tensor:
        """The delayed frames ``(N, *shape)``: ``x_{t − d_e}`` per environment."""
        slot = (self.head - self.delays) % self.length
        return self.buf[self._rows, slot]


def max_steps(max_seconds: float, control_dt: float) -> int:
    """Largest delay in steps for delays up to ``max_seconds``."""
    return int(math.floor(max_seconds / control_dt + 0.5 + 1e-9))
