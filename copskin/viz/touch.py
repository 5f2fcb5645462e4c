"""One frame of touch → everything the page draws: CoP per module and the world-frame markers.

:class:`TouchModel` holds the whole hand's taxel geometry (the 18 modules of
:func:`copskin.tactile.xela.allegro_right`, module order, ``T = 368`` taxels) and a
:class:`~copskin.tactile.multi.MultiCoPModel` over them. :meth:`TouchModel.compute` takes the
sensor-frame taxel forces ``(T, 3)`` N of one frame and the hand's :class:`~.kinematics.HandPose`
and returns a :class:`TouchView`:

* the CoP of every module, sensor frame (``cop_force``, ``cop_point`` ``(M, 3)``,
  ``cop_active (M,)``): ``taxels_to_cop`` of that module's taxels — the full 3D estimate
  (the viewer shows what the skin felt; the policy's normal-only projection is the deploy
  view's observation panel), ``method`` ``"paper"`` as the deploy observation by default;
* ``module_force (M,)`` N: ``|F_S|`` of active modules, 0 otherwise (the force traces);
* the taxel and CoP markers in W (:mod:`.markers`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from copskin.tactile.multi import MultiCoPModel
from copskin.tactile.xela import allegro_right

from .markers import CoPMarkers, MarkerStyle, TaxelMarkers, cop_markers, taxel_markers

__all__ = ["TouchModel", "TouchView"]


@dataclass(frozen=True)
class TouchView:
    """What one frame shows (see the module docstring)."""

    taxels: TaxelMarkers
    cop: CoPMarkers
    cop_force: np.ndarray
    cop_point: np.ndarray
    cop_active: np.ndarray
    module_force: np.ndarray


class TouchModel:
    """Taxel geometry and CoP of the whole hand (module docstring).

    Args:
        style: marker scales (:class:`~.markers.MarkerStyle`).
        method: ``taxels_to_cop`` method, ``"paper"`` or ``"refined"``.
    """

    def __init__(self, style: MarkerStyle | None = None, method: str = "paper"):
        self.style = MarkerStyle() if style is None else style
        self.arrays = allegro_right()
        self.modules = tuple(self.arrays)
        self.counts = np.array([a.num_taxels for a in self.arrays.values()])
        self.offsets = np.concatenate([[0], np.cumsum(self.counts)])
        self.num_taxels = int(self.offsets[-1])
        self.positions_s = np.concatenate([a.positions.numpy() for a in self.arrays.values()])
        self.module_of = np.repeat(np.arange(len(self.modules)), self.counts)
        self.cop = MultiCoPModel(list(self.arrays.values()), method=method, grouping="pad")

    def split(self, forces_s) -> list[torch.Tensor]:
        """``(T, 3)`` module-order forces → per-module float64 tensors ``(N_m, 3)``."""
        f = torch.as_tensor(np.asarray(forces_s, dtype=np.float64))
        return [f[a:b] for a, b in zip(self.offsets[:-1], self.offsets[1:])]

    def compute(self, forces_s, pose) -> TouchView:
        """The :class:`TouchView` of sensor-frame taxel forces ``(T, 3)`` N at ``pose``."""
        f = np.asarray(forces_s, dtype=np.float64)
        if f.shape != (self.num_taxels, 3):
            raise ValueError(f"forces_s: expected shape ({self.num_taxels}, 3) N in module order, got {f.shape}")
        if not np.all(np.isfinite(f)):
            raise ValueError("forces_s: contains NaN or Inf")
        with torch.no_grad():
            res = self.cop.taxels_to_cop(self.split(f))
        F, P, on = res.force.numpy(), res.point.numpy(), res.active.numpy().astype(bool)
        F = np.where(on[:, None], F, 0.0)
        P = np.where(on[:, None], P, 0.0)
        taxels = taxel_markers(pose.module_R, pose.module_p, self.module_of, self.positions_s, f, self.style)
        cop = cop_markers(pose.module_R, pose.module_p, F, P, on, self.style)
        return TouchView(taxels, cop, F, P, on, np.linalg.norm(F, axis=-1))
