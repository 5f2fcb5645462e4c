"""Observation history stacking for the feed-forward baseline (paper: MLP on N stacked observations).

:class:`HistoryWrapper` wraps a VecEnv (a :class:`copskin.tasks.base.Task`) and replaces every
observation group ``g`` of shape ``(E, D_g)`` by the concatenation of its last ``N``
observations, oldest first::

    stacked_t = [ o_{t−N+1} | ... | o_{t−1} | o_t ]            shape (E, N · D_g)

At an episode start (a ``done`` returned by ``step``: the env has already reset that
environment and returns its first observation) the history of that environment is filled
with that first observation (``o_{t−k} := o_t`` for all k), so nothing leaks across episodes.
Everything else (``num_envs``, ``num_actions``, ``cfg`` ...) is forwarded to the wrapped env.
"""

from __future__ import annotations

import torch

__all__ = ["HistoryWrapper"]


class HistoryWrapper:
    """``HistoryWrapper(env, n)``: the VecEnv contract with N-stacked observation groups."""

    def __init__(self, env, n: int):
        if int(n) < 1:
            raise ValueError(f"HistoryWrapper n: expected N >= 1 stacked observations, got {n}")
        self.env = env
        self.n = int(n)
        self._hist: dict[str, torch.Tensor] = {}
        self._fill(env.get_observations(), None)

    def __getattr__(self, name):  # forwarded: num_envs, num_actions, cfg, device, max_episode_length ...
        if name == "env":
            raise AttributeError(name)
        return getattr(self.env, name)

    @property
    def episode_length_buf(self):
        return self.env.episode_length_buf

    @episode_length_buf.setter
    def episode_length_buf(self, value):
        self.env.episode_length_buf = value

    def _fill(self, obs, ids: torch.Tensor | None) -> None:
        for k, v in obs.items():
            if ids is None or k not in self._hist:
                self._hist[k] = v.unsqueeze(1).repeat(1, self.n, 1).clone()
            else:
                self._hist[k][ids] = v[ids].unsqueeze(1).expand(-1, self.n, -1)

    def _stacked(self):
        from tensordict import TensorDict

        E = self.env.num_envs
        return TensorDict({k: h.reshape(E, -1).clone() for k, h in self._hist.items()}, batch_size=[E])

    def get_observations(self):
        return self._stacked()

    def reset(self):
        obs, extras = self.env.reset()
        self._fill(obs, None)
        return self._stacked(), extras

    def step(self, actions):
        obs, rew, dones, extras = self.env.step(actions)
        for k, v in obs.items():
            h = self._hist[k]
            h[:, :-1] = h[:, 1:].clone()
            h[:, -1] = v
        ids = (dones > 0).nonzero().flatten()
        if len(ids):
            self._fill(obs, ids)
        return self._stacked(), rew, dones, extras

    def layout(self, names: list[str]) -> list[str]:
        """Stacked names: ``t-{N-1}/<name> ... t-0/<name>`` for a group's per-step ``names``."""
        return [f"t-{self.n - 1 - k}/{nm}" for k in range(self.n) for nm in names]
