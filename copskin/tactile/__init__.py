"""The tactile core: taxel geometry, the differentiable taxel↔CoP mapping, rotations and
observation encodings. Depends only on torch, numpy, roma and pyyaml."""

from . import xela
from .cop import CoPModel, CoPResult, cop_to_taxels, sensor_to_taxel, taxel_to_sensor, taxels_to_cop
from .geometry import SensorArray
from .multi import MultiCoPModel
from .representations import REPRESENTATIONS, encode, layout, mask_taxels, obs_dim
from .rotations import RotationParameters, svd_project

__all__ = [
    "SensorArray", "CoPModel", "CoPResult", "MultiCoPModel", "taxels_to_cop", "cop_to_taxels",
    "taxel_to_sensor", "sensor_to_taxel", "REPRESENTATIONS", "encode", "layout", "mask_taxels",
    "obs_dim", "RotationParameters", "svd_project", "xela",
]
