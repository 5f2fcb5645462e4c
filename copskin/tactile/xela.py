"""XELA uSkin modules of the Allegro hand, and the whole-hand stream order.

Builders (geometry in each module's own sensor frame ``S``, metres; hardware.md §2):

* :func:`patch4x4` — phalanx patch ``uSPa44``, 16 taxels, pitch 4.6667 mm;
* :func:`palm4x6` — palm patch ``uSPa46``, 24 taxels, pitch 7.24 × 7.17 mm;
* :func:`fingertip` — curved tip ``uSCuAH``, 30 taxels (surface fit in :mod:`.xela_tip`);
* :func:`allegro_right` — all 18 modules of the right hand by canonical name (368 taxels).

Flat patches: taxel ``k`` (vendor number ``k + 1``) sits in row ``r = 4 − k // C`` and column
``c = k % C + 1`` (``C`` columns; vendor taxels 1..C form row r = 4); the inward normal is
``(0, 0, −1)`` and the taxel frame is the module frame (``R_i = I``, so ``R_i[:, 2] = −n_i``).

Every module is described in its own frame: the ``F_proximal_b`` patches, mounted rotated
180° and streaming their taxels 16..01, have the same geometry as any 4×4 patch; the rotation
belongs to their placement on the link and the reversed order to the stream map.

Stream order (hardware.md §4): the whole-hand frame holds 368 taxel triples in an interleaved
order given by ``data/whole_hand_stream_order.csv``; :func:`stream_order`,
:func:`stream_to_modules` and :func:`modules_to_stream` are the explicit index map.
"""

from __future__ import annotations

import csv
import functools
import io
from importlib import resources
from typing import Any, Mapping

import numpy as np
import torch

from .geometry import SensorArray
from . import xela_tip

__all__ = ["PATCH_PITCH", "PALM_PITCH_X", "PALM_PITCH_Y", "PALM_PITCH", "MODULES", "NUM_TAXELS",
           "patch4x4", "palm4x6", "fingertip", "allegro_right", "module_names", "module_slices", "stream_order",
           "stream_indices", "stream_to_modules", "modules_to_stream"]

PATCH_PITCH = 4.6667e-3  # m, x and y
PATCH_LAYER = 4.0e-3  # m, taxel layer above the module origin
PALM_PITCH_X, PALM_PITCH_Y = 7.24e-3, 7.17e-3
#: the palm's single ``pitch`` attribute: the mean of its x and y pitches (m)
PALM_PITCH = 0.5 * (PALM_PITCH_X + PALM_PITCH_Y)
PALM_LAYER = 5.0e-3

MODEL_PATCH, MODEL_PALM, MODEL_TIP = "uSPa44", "uSPa46", "uSCuAH"
_TAXELS = {MODEL_PATCH: 16, MODEL_PALM: 24, MODEL_TIP: 30}

#: the 18 modules of the right hand in the library's stable order: fingers index, middle,
#: ring from the palm outward (proximal a, proximal b, middle, tip), then the thumb
#: (middle, distal, tip), then the palm (1, 2, 3). Entries: (name, XELA module id, model).
MODULES: tuple[tuple[str, str, str], ...] = tuple(
    [(f"{f}_{part}", f"{d}{j}", model)
     for f, d in (("index", 1), ("middle", 2), ("ring", 3))
     for j, (part, model) in enumerate((("proximal_a", MODEL_PATCH), ("proximal_b", MODEL_PATCH),
                                        ("middle", MODEL_PATCH), ("tip", MODEL_TIP)))]
    + [("thumb_middle", "01", MODEL_PATCH), ("thumb_distal", "02", MODEL_PATCH),
       ("thumb_tip", "03", MODEL_TIP)]
    + [(f"palm_{j}", f"5{j}", MODEL_PALM) for j in (1, 2, 3)]
)
NUM_TAXELS = sum(_TAXELS[m] for _, _, m in MODULES)  # 368


def module_names() -> tuple[str, ...]:
    """The 18 canonical module names in :data:`MODULES` order."""
    return tuple(name for name, _, _ in MODULES)


def module_slices() -> dict[str, slice]:
    """Module name → its rows in **module order** (the modules of :data:`MODULES` concatenated:
    taxel ``k`` of module ``m`` at row ``offset(m) + k``, :data:`NUM_TAXELS` rows in all)."""
    out, off = {}, 0
    for name, _, model in MODULES:
        out[name] = slice(off, off + _TAXELS[model])
        off += _TAXELS[model]
    return out


def _flat_patch(name, module_id, model, cols, pitch_x, pitch_y, x0, y0, layer, pitch):
    n = 4 * cols
    k = np.arange(n)
    r = 4 - k // cols
    c = k % cols + 1
    pos = np.stack([c * pitch_x + x0, r * pitch_y + y0, np.full(n, layer)], axis=1)
    normals = np.tile([0.0, 0.0, -1.0], (n, 1))
    rot = np.tile(np.eye(3), (n, 1, 1))
    grid = k.reshape(4, cols)  # row 0 = r = 4 (largest y) on top
    return SensorArray.create(name, pos, normals, rot, module_id=module_id, model=model,
                              pitch=pitch, grid=grid.tolist())


def patch4x4(name: str = "patch4x4", module_id: str = "") -> SensorArray:
    """Flat 4×4 phalanx patch ``uSPa44``: 16 taxels at
    ``x = c·4.6667 + 0.7`` mm, ``y = r·4.6667 + 0.15`` mm, ``z = 4.0`` mm (c = 1..4, r = 4..1);
    inward normal (0, 0, −1), ``R_i = I``; pitch 4.6667e-3 m; centre ≈ (12.37, 11.82, 4.0) mm."""
    return _flat_patch(name, module_id, MODEL_PATCH, 4, PATCH_PITCH, PATCH_PITCH,
                       0.7e-3, 0.15e-3, PATCH_LAYER, PATCH_PITCH)


def palm4x6(name: str = "palm4x6", module_id: str = "") -> SensorArray:
    """Flat 4×6 palm patch ``uSPa46``: 24 taxels at ``x = c·7.24 − 23.7`` mm (c = 1..6),
    ``y = r·7.17 − 17.8`` mm (r = 4..1; vendor taxels 1..6 form row r = 4), ``z = 5`` mm;
    inward normal (0, 0, −1), ``R_i = I``. ``pitch`` is the mean 7.205e-3 m of the two
    pitches (it only sets the CoP spread and the 1.5-pitch neighbourhood, which then holds
    the 8 surrounding taxels, diagonals at 10.19 mm included)."""
    return _flat_patch(name, module_id, MODEL_PALM, 6, PALM_PITCH_X, PALM_PITCH_Y,
                       -23.7e-3, -17.8e-3, PALM_LAYER, PALM_PITCH)


def fingertip(name: str = "fingertip", module_id: str = "") -> SensorArray:
    """Curved fingertip ``uSCuAH``: 30 taxels from the vendor table (``k`` = number − 1).

    Inward normals ``n_k = −∇Q/‖∇Q‖`` of the fitted surface (:mod:`.xela_tip`); rotations
    with ``R_k[:, 2] = −n_k`` and ``R_k[:, 0]`` the angle-derived x axis (URDF-rpy order)
    made orthogonal to it; pitch = median nearest-neighbour distance (≈ 6.41 mm)."""
    pos = xela_tip.tip_positions()
    outward = xela_tip.surface_normals(xela_tip.TIP_SURFACE, pos)
    rot = xela_tip.tip_rotations()
    return SensorArray.create(name, pos, -outward, rot, module_id=module_id, model=MODEL_TIP,
                              grid=xela_tip.TIP_GRID)


_BUILDERS = {MODEL_PATCH: patch4x4, MODEL_PALM: palm4x6, MODEL_TIP: fingertip}


def allegro_right() -> dict[str, SensorArray]:
    """All 18 XELA modules of the right Allegro hand, name → :class:`SensorArray` in
    :data:`MODULES` order, each in its own module frame with its XELA id and model."""
    return {name: _BUILDERS[model](name, module_id) for name, module_id, model in MODULES}


# --- whole-hand stream order -------------------------------------------------------------
@functools.lru_cache(maxsize=1)
def _stream_table() -> tuple[tuple[tuple[str, int], ...], dict[str, np.ndarray]]:
    text = resources.files("copskin.tactile").joinpath("data/whole_hand_stream_order.csv").read_text()
    rows = list(csv.DictReader(io.StringIO(text)))
    by_id = {mid: (name, model) for name, mid, model in MODULES}
    order: list[tuple[str, int]] = []
    for s, row in enumerate(rows):
        if int(row["stream_index"]) != s:
            raise ValueError(f"whole_hand_stream_order.csv: row {s} has stream_index {row['stream_index']}")
        mid = row["module_id"].strip()
        if mid not in by_id or by_id[mid][1] != row["module_model"].strip():
            raise ValueError(f"whole_hand_stream_order.csv: row {s}: unknown module {mid!r}/{row['module_model']!r}")
        order.append((by_id[mid][0], int(row["taxel_number"]) - 1))
    if len(order) != NUM_TAXELS or len(set(order)) != NUM_TAXELS:
        raise ValueError(f"whole_hand_stream_order.csv: expected {NUM_TAXELS} distinct taxels, got "
                         f"{len(set(order))} distinct in {len(order)} rows")
    idx = {name: np.full(_TAXELS[model], -1, dtype=np.int64) for name, _, model in MODULES}
    for s, (name, k) in enumerate(order):
        if not 0 <= k < len(idx[name]):
            raise ValueError(f"whole_hand_stream_order.csv: row {s}: taxel {k + 1} out of range for {name}")
        idx[name][k] = s
    for a in idx.values():
        a.setflags(write=False)
    return tuple(order), idx


def stream_order() -> tuple[tuple[str, int], ...]:
    """For each of the 368 stream positions, ``(module name, taxel index k)``."""
    return _stream_table()[0]


def stream_indices() -> dict[str, np.ndarray]:
    """Module name → ``(N,)`` int64 stream positions: module taxel ``k`` is at ``idx[k]``."""
    return dict(_stream_table()[1])


@functools.lru_cache(maxsize=1)
def _module_to_stream_perm() -> np.ndarray:
    # position s of the stream holds entry perm[s] of the modules concatenated in MODULES order
    offsets, off = {}, 0
    for name, _, model in MODULES:
        offsets[name] = off
        off += _TAXELS[model]
    perm = np.array([offsets[name] + k for name, k in stream_order()], dtype=np.int64)
    perm.setflags(write=False)
    return perm


def _take(x, idx: np.ndarray):
    if isinstance(x, torch.Tensor):
        return x.index_select(-2, torch.from_numpy(np.array(idx)).to(x.device))
    return np.take(x, idx, axis=-2)


def stream_to_modules(x: Any) -> dict[str, Any]:
    """Split whole-hand taxel data ``x (..., 368, 3)`` (torch or numpy) into
    name → ``(..., N, 3)`` in :data:`MODULES` order (same type, dtype and device; torch
    indexing keeps gradients)."""
    if not isinstance(x, torch.Tensor):
        x = np.asarray(x)
    if x.ndim < 2 or tuple(x.shape[-2:]) != (NUM_TAXELS, 3):
        raise ValueError(f"stream_to_modules x: expected shape (..., {NUM_TAXELS}, 3), got {tuple(x.shape)}")
    return {name: _take(x, idx) for name, idx in _stream_table()[1].items()}


def modules_to_stream(d: Mapping[str, Any]) -> Any:
    """Inverse of :func:`stream_to_modules`: name → ``(..., N, 3)`` for all 18 modules (same
    leading shape, all torch or all numpy) → ``(..., 368, 3)`` in stream order."""
    if not isinstance(d, Mapping):
        raise ValueError(f"modules_to_stream d: expected a mapping name -> (..., N, 3), got {type(d).__name__}")
    names = module_names()
    missing = [n for n in names if n not in d]
    extra = [n for n in d if n not in names]
    if missing or extra:
        raise ValueError(f"modules_to_stream d: missing modules {missing}, unknown modules {extra}")
    is_torch = isinstance(d[names[0]], torch.Tensor)
    parts, lead = [], None
    for name, _, model in MODULES:
        v = d[name]
        if isinstance(v, torch.Tensor) != is_torch:
            raise ValueError(f"modules_to_stream d[{name!r}]: mixes torch tensors and numpy arrays")
        v = v if is_torch else np.asarray(v)
        if v.ndim < 2 or tuple(v.shape[-2:]) != (_TAXELS[model], 3):
            raise ValueError(f"modules_to_stream d[{name!r}]: expected shape (..., {_TAXELS[model]}, 3), "
                             f"got {tuple(v.shape)}")
        if lead is None:
            lead = tuple(v.shape[:-2])
        elif tuple(v.shape[:-2]) != lead:
            raise ValueError(f"modules_to_stream d[{name!r}]: leading shape {tuple(v.shape[:-2])} differs "
                             f"from {lead}")
        parts.append(v)
    cat = torch.cat(parts, dim=-2) if is_torch else np.concatenate(parts, axis=-2)
    return _take(cat, _module_to_stream_perm())
