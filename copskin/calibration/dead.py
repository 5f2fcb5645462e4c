"""Dead taxels a bring-up knows: left out of the orientation fit, written back nominal and flagged.

``copskin hw check`` finds the taxels of a skin that read nothing (dead or stuck) and writes
them in the client's calibration file (``masked``); the client then reads them as 0 N in every
frame. A recording of such a module has channels that are constant over all frames, which
:func:`.problem.check_channels` refuses (a dead channel nobody declared is a fault to fix). A
declared-dead taxel is instead *absent*: :func:`.problem.prepare` (``dead=``) fits the module as
if it had no taxel there — the live taxels' geometry (:func:`live_array`; pitch and the surface
curvature of the whole module kept, so the live taxels' surface is the module's), their
readings, their CoP points — and :func:`expand_result` puts the result back on the whole
module: the dead taxels' rotations are the nominal ones, their predicted std infinite, their
active frames 0, and they are flagged. Nothing is learned about a dead taxel; nothing about
the live ones is learned from its zeros.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from copskin.tactile.geometry import SensorArray

__all__ = ["check_dead", "parse_dead", "live_indices", "live_array", "expand_rotations", "expand_result"]


def check_dead(dead, num_taxels: int, module: str = "") -> tuple:
    """``dead`` as a sorted tuple of distinct module indices in ``[0, num_taxels)``; a clear
    error naming the argument otherwise (at least one taxel must stay live)."""
    try:
        idx = [int(i) for i in dead]
    except (TypeError, ValueError):
        raise ValueError(f"dead: expected taxel indices (integers), got {dead!r}") from None
    if any(int(i) != i for i in dead):
        raise ValueError(f"dead: expected integer taxel indices, got {list(dead)!r}")
    bad = [i for i in idx if not 0 <= i < num_taxels]
    if bad:
        raise ValueError(f"dead: taxel {bad[0]} is outside {module or 'the module'}'s 0..{num_taxels - 1}")
    if len(set(idx)) != len(idx):
        raise ValueError(f"dead: taxel {[i for i in idx if idx.count(i) > 1][0]} is listed twice")
    if len(idx) >= num_taxels:
        raise ValueError(f"dead: all {num_taxels} taxels of {module or 'the module'} declared dead; nothing to fit")
    return tuple(sorted(idx))


def parse_dead(text: str) -> tuple:
    """``"4,14"`` → ``(4, 14)`` (0-based module indices; empty text: none)."""
    text = text.strip()
    if not text:
        return ()
    try:
        return tuple(int(v) for v in text.split(","))
    except ValueError:
        raise ValueError(f"expected comma-separated 0-based taxel indices, e.g. 4,14; got {text!r}") from None


def live_indices(num_taxels: int, dead) -> np.ndarray:
    """Module indices ``(L,)`` of the taxels not in ``dead``, in module order."""
    gone = set(int(i) for i in dead)
    return np.array([i for i in range(num_taxels) if i not in gone], dtype=np.int64)


def live_array(array: SensorArray, dead) -> SensorArray:
    """``array`` without the taxels ``dead``: positions, normals and rotations of the others;
    the module's pitch; neighbours re-indexed among the live taxels; the live taxels' surface
    curvature taken from the whole module (a hole does not flatten the surface round it)."""
    live = live_indices(array.num_taxels, dead).tolist()
    new = {old: k for k, old in enumerate(live)}
    nb = tuple(tuple(new[j] for j in array.neighbors[i] if j in new) for i in live)
    grid = None
    if array.grid is not None:
        grid = tuple(tuple(new.get(j, -1) if j >= 0 else -1 for j in row) for row in array.grid)
    sub = SensorArray.create(array.name, array.positions_np[live], array.normals_np[live],
                             array.rotations_np[live], module_id=array.module_id, model=array.model,
                             pitch=array.pitch, neighbors=nb, grid=grid)
    shape = array.shape_operators.numpy()[live].copy()
    sub._cache["shape_np"] = shape
    return sub


def expand_rotations(rotations_live, problem) -> np.ndarray:
    """The live taxels' rotations ``(L, 3, 3)`` on the whole module ``(N, 3, 3)``: nominal at the
    dead taxels. A problem without dead taxels returns ``rotations_live`` as an array."""
    R = np.asarray(rotations_live, dtype=np.float64)
    if not problem.dead:
        return R
    full = problem.nominal_module_rotations.copy()
    full[problem.live] = R
    return full


def expand_result(res, problem):
    """A :class:`~.orientation.FitResult` of a problem with dead taxels on the whole module:
    rotations (fitted, initial, nominal, Adam) with the dead taxels' nominal, ``angle_std_deg``
    infinite there, ``active_samples`` 0, the dead taxels flagged, per-taxel gains 1 (nominal:
    nothing is known), and ``rms_at`` taking whole-module rotations (the dead taxels' are
    ignored: they read nothing). The result itself when nothing is dead."""
    if not problem.dead:
        return res
    live, n = problem.live, problem.nominal_module_rotations.shape[0]

    def full(values, fill):
        v = np.asarray(values)
        out = np.full((n,) + v.shape[1:], fill, dtype=np.result_type(v.dtype, type(fill)))
        out[live] = v
        return out

    pred = res.predictor
    return replace(res, rotations=expand_rotations(res.rotations, problem),
                   init_rotations=expand_rotations(res.init_rotations, problem),
                   nominal_rotations=expand_rotations(res.nominal_rotations, problem),
                   adam_rotations=None if res.adam_rotations is None else expand_rotations(res.adam_rotations, problem),
                   angle_std_deg=full(res.angle_std_deg, np.inf).astype(np.float64),
                   active_samples=full(res.active_samples, 0),
                   flagged=sorted(set(int(live[i]) for i in res.flagged) | set(problem.dead)),
                   taxel_gains=None if res.taxel_gains is None else full(res.taxel_gains, 1.0).astype(np.float64),
                   predictor=None if pred is None else (lambda R, _p=pred, _l=live: _p(R[_l])))

