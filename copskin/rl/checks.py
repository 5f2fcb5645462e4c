"""Training checks (``paper_spec.md`` Decisions): a trained policy against a zero-action
policy and an untrained one, on the same evaluation environments, with a margin.

:func:`compare` evaluates three policies with :func:`~copskin.rl.protocol.rollout` on an
identically seeded batch of ``trials`` environments each:

- ``trained`` — the run's checkpoint (deterministic: the Gaussian's mean);
- ``untrained`` — the same networks freshly initialised with the run's seed (what iteration
  0 starts from), deterministic;
- ``zero`` — action 0 every step: the joint targets stay at the reset pose.

and reports per policy the mean first-episode duration (s; for balancing the time-to-fall
with time-outs at the cap), the fraction ended by a task termination and the mean episode
return. :func:`improved` is the asserted check: trained − max(untrained, zero) ≥ margin.
"""

from __future__ import annotations

from pathlib import Path

import torch

from .config import RunConfig
from .protocol import EVAL_SEED_OFFSET, rollout
from .runner import build_runner, load_policy, make_env

__all__ = ["ZeroPolicy", "untrained_policy", "compare", "improved"]


class ZeroPolicy:
    """``policy(obs) = 0``: the hand holds its reset pose (rsl-rl inference interface)."""

    is_recurrent = False

    def __init__(self, num_actions: int = 16):
        self.num_actions = int(num_actions)

    def __call__(self, obs):
        return torch.zeros((obs.batch_size[0], self.num_actions), dtype=torch.float32)

    def reset(self, dones=None):
        pass


def untrained_policy(cfg, env):
    """rsl-rl's actor as initialised for ``cfg`` (seeded like :func:`~copskin.rl.runner.train`)."""
    torch.manual_seed(cfg.seed * 1000003)
    return build_runner(cfg, env, None, "cpu").get_inference_policy("cpu")


def compare(run_dir, trials: int = 16, checkpoint=None, seed_offset: int = EVAL_SEED_OFFSET + 500,
            **env_overrides) -> dict[str, dict]:
    """``{"trained"|"untrained"|"zero": {"duration_s", "terminated", "return"}}`` (module docstring)."""
    run_dir = Path(run_dir)
    cfg = RunConfig.load(run_dir / "run.yaml")
    out = {}
    for name in ("trained", "untrained", "zero"):
        env = make_env(cfg, seed_offset=seed_offset, num_envs=trials, **env_overrides)
        if name == "trained":
            policy = load_policy(run_dir, checkpoint, env=env)[3]
        elif name == "untrained":
            policy = untrained_policy(cfg, env)
        else:
            policy = ZeroPolicy(env.num_actions)
        r = rollout(policy, env)
        out[name] = {"duration_s": float(r["time_s"].mean()), "terminated": float(r["terminated"].double().mean()),
                     "return": float(r["reward"].mean())}
    return out


def improved(result: dict, margin: float, key: str = "duration_s") -> bool:
    """``trained[key] − max(untrained[key], zero[key]) ≥ margin``."""
    return result["trained"][key] - max(result["untrained"][key], result["zero"][key]) >= margin
