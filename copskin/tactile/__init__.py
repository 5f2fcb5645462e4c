"""The tactile core: taxel geometry, the differentiable taxel↔CoP mapping, rotations and
observation encodings. Depends only on torch, numpy, roma and pyyaml."""

from . import xela
from .geometry import SensorArray

__all__ = ["SensorArray", "xela"]
