"""The round-trip experiment ``cop_to_taxels → noise → taxels_to_cop`` on random contacts.

Shared by the tests, ``copskin demo`` and the documentation so that every printed error comes
from the same code. Contacts: a uniform random point on the array's taxel surface
(:meth:`SensorArray.sample_surface`), a normal load ``U(0.2, 2) N`` along the inward surface
normal there plus a tangential shear of uniform random direction and magnitude
``U(0, 0.5) ×`` the normal load; i.i.d. Gaussian taxel noise per axis.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from .cop import CoPModel
from .geometry import SensorArray
from .surface import idw_normal

__all__ = ["random_contacts", "round_trip", "RoundTripErrors"]


def random_contacts(array: SensorArray, num: int, generator: torch.Generator,
                    load: tuple[float, float] = (0.2, 2.0), max_shear_ratio: float = 0.5,
                    dtype: torch.dtype = torch.float64) -> tuple[torch.Tensor, torch.Tensor]:
    """``(force (num, 3), point (num, 3))`` in the array's sensor frame (N, m)."""
    point = array.sample_surface(num, generator=generator, dtype=dtype)
    pos, nrm = array.geometry(dtype)
    n = idw_normal(point, pos, nrm, 1e-4 * array.pitch)
    fn = load[0] + (load[1] - load[0]) * torch.rand(num, 1, generator=generator, dtype=dtype)
    t = torch.randn(num, 3, generator=generator, dtype=dtype)
    t = t - n * (t * n).sum(-1, keepdim=True)
    t = t / t.norm(dim=-1, keepdim=True)
    ratio = max_shear_ratio * torch.rand(num, 1, generator=generator, dtype=dtype)
    return fn * (n + ratio * t), point


@dataclass
class RoundTripErrors:
    """Per-contact errors: ``point_mm (num,)``, ``force_pct (num,)`` (‖Δf‖/‖f‖ in %)."""

    point_mm: torch.Tensor
    force_pct: torch.Tensor

    def summary(self) -> dict[str, float]:
        return {"point_mean_mm": float(self.point_mm.mean()),
                "point_p95_mm": float(self.point_mm.quantile(0.95)),
                "force_mean_pct": float(self.force_pct.mean()),
                "force_p95_pct": float(self.force_pct.quantile(0.95))}


def round_trip(array: SensorArray, method: str, num: int = 500, noise: float = 0.005,
               seed: int = 0, **model_kwargs) -> RoundTripErrors:
    """Simulate ``num`` contacts with ``cop_to_taxels``, add ``noise`` N per axis, recover them."""
    g = torch.Generator().manual_seed(seed)
    model = CoPModel(array, method=method, **model_kwargs)
    force, point = random_contacts(array, num, g)
    with torch.no_grad():
        taxels = model.cop_to_taxels(force, point)
        taxels = taxels + noise * torch.randn(taxels.shape, generator=g, dtype=taxels.dtype)
        res = model.taxels_to_cop(taxels)
    return RoundTripErrors(point_mm=(res.point - point).norm(dim=-1) * 1e3,
                           force_pct=(res.force - force).norm(dim=-1) / force.norm(dim=-1) * 100)
