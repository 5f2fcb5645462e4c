"""Training, evaluation and export of touch-conditioned policies with rsl-rl-lib 5.x.

- :mod:`.config` — the paper's PPO setup as dataclasses (:class:`RunConfig`, presets);
- :mod:`.history` — N-step observation stacking for the MLP baseline;
- :mod:`.runner` — run directories, training, checkpoints, resume, multi-GPU device;
- :mod:`.protocol`, :mod:`.evaluate` — the paper's evaluation protocol and its tables;
- :mod:`.checks` — trained vs untrained vs zero-action comparisons;
- :mod:`.export` — TorchScript / ONNX with a parity check and the deployment sidecar;
- :mod:`.sweep`, :mod:`.plot`, :mod:`.ship`.

Their stages of ``copskin demo`` (a short training run, the shipped policy) are in
:mod:`copskin.cli.demo`.

rsl-rl, tensordict and tensorboard are the ``rl`` extra; they are imported inside functions.
"""

from .config import ModelConfig, PPOConfig, RunConfig, preset

__all__ = ["RunConfig", "PPOConfig", "ModelConfig", "preset"]
