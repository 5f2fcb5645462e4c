"""The seven contact encodings of the paper, as flat observation vectors.

For ``M`` observed modules (default: the four fingertips) with ``N_m`` taxels each, the
contact part of the actor observation is, per encoding (module-major, modules in the given
order, all vectors in each module's sensor frame ``S``, SI units):

==========  ==========  ========================================================  ==========
name        dim         per module                                                4 tips
==========  ==========  ========================================================  ==========
``base``    0           nothing (proprioception only)                             0
``bin``     M           ``1`` if the module is in contact, else ``0``             4
``mag``     M           ``‖f_cop‖`` (N)                                           4
``vec``     3M          ``f_cop`` (N)                                             12
``pos``     3M          ``p_cop`` (m)                                             12
``cop``     6M          ``f_cop`` then ``p_cop``                                  24
``taxel``   3 Σ N_m     every taxel force ``f_i`` (sensor frame), taxel order      360
==========  ==========  ========================================================  ==========

Inactive modules contribute zeros (``f = p = 0``), never NaN. The force is whatever the CoP
source gives: by default (observation pipeline) only its surface-normal component.
:func:`mask_taxels` drops a fraction of the raw taxels per frame (the paper's 40 % masked test).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

from .cop import CoPResult

__all__ = ["REPRESENTATIONS", "obs_dim", "layout", "encode", "mask_taxels"]

REPRESENTATIONS = ("base", "bin", "mag", "vec", "pos", "taxel", "cop")
_PER_MODULE = {"base": (), "bin": ("contact",), "mag": ("force_norm",),
               "vec": ("fx", "fy", "fz"), "pos": ("px", "py", "pz"),
               "cop": ("fx", "fy", "fz", "px", "py", "pz")}


def _check_name(name: str) -> None:
    if name not in REPRESENTATIONS:
        raise ValueError(f"representation: expected one of {REPRESENTATIONS}, got {name!r}")


def obs_dim(name: str, taxel_counts: Sequence[int]) -> int:
    """Flat dimension of encoding ``name`` for modules with ``taxel_counts`` taxels each."""
    _check_name(name)
    if name == "taxel":
        return 3 * int(sum(taxel_counts))
    return len(_PER_MODULE[name]) * len(taxel_counts)


def layout(name: str, module_names: Sequence[str], taxel_counts: Sequence[int]) -> list[str]:
    """Label of every entry of the flat encoding, e.g. ``"index_tip/fx"`` or ``"index_tip/7/z"``."""
    _check_name(name)
    if len(module_names) != len(taxel_counts):
        raise ValueError("module_names and taxel_counts: expected the same length")
    if name == "taxel":
        return [f"{m}/{k}/{ax}" for m, n in zip(module_names, taxel_counts)
                for k in range(n) for ax in "xyz"]
    return [f"{m}/{f}" for m in module_names for f in _PER_MODULE[name]]


def encode(name: str, cop: CoPResult | None = None,
           taxel_forces: Sequence[torch.Tensor] | torch.Tensor | None = None,
           batch_shape: Sequence[int] | None = None) -> torch.Tensor:
    """Flat encoding ``(..., D)`` of the CoP of ``M`` modules (fields ``(..., M, 3)``) or of
    the taxel forces (``taxel``: a list of ``(..., N_m, 3)`` or one ``(..., ΣN, 3)`` tensor).

    ``base`` returns an empty ``(..., 0)`` tensor: give ``cop`` or ``batch_shape`` for its shape.
    """
    _check_name(name)
    if name == "taxel":
        if taxel_forces is None:
            raise ValueError("taxel_forces: required for the 'taxel' encoding")
        t = taxel_forces if isinstance(taxel_forces, torch.Tensor) else torch.cat(list(taxel_forces), -2)
        return t.flatten(-2)
    if name == "base":
        if cop is not None:
            like = cop.force
            return like.new_zeros((*like.shape[:-2], 0))
        if batch_shape is None:
            raise ValueError("base: give cop or batch_shape to size the empty encoding")
        return torch.zeros((*batch_shape, 0))
    if cop is None:
        raise ValueError(f"cop: required for the {name!r} encoding")
    if cop.force.dim() < 2 or cop.force.shape[-1] != 3:
        raise ValueError(f"cop.force: expected shape (..., M, 3), got {tuple(cop.force.shape)}")
    if name == "bin":
        return cop.active.to(cop.force.dtype)
    if name == "mag":
        return cop.force.norm(dim=-1)
    if name == "vec":
        return cop.force.flatten(-2)
    if name == "pos":
        return cop.point.flatten(-2)
    return torch.cat([cop.force, cop.point], -1).flatten(-2)


def mask_taxels(forces: torch.Tensor, fraction: float,
                generator: torch.Generator | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """Zero ``round(fraction · N)`` randomly chosen taxels per frame of ``forces (..., N, 3)``.

    Returns ``(masked forces, valid)`` with ``valid (..., N)`` False where a taxel was dropped,
    a fresh subset for every frame.
    """
    if not 0.0 <= fraction <= 1.0:
        raise ValueError(f"fraction: expected a value in [0, 1], got {fraction}")
    if forces.dim() < 2 or forces.shape[-1] != 3:
        raise ValueError(f"forces: expected shape (..., N, 3), got {tuple(forces.shape)}")
    n = forces.shape[-2]
    k = int(round(fraction * n))
    scores = torch.rand(forces.shape[:-1], generator=generator, device=forces.device if generator is None else "cpu")
    scores = scores.to(forces.device)
    rank = scores.argsort(-1).argsort(-1)
    valid = rank >= k
    return forces * valid.unsqueeze(-1).to(forces.dtype), valid
