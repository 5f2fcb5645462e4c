"""The calibrated-rotations YAML that ``copskin calibrate fit`` writes and the tactile core loads.

Schema ``copskin.taxel_rotations/1``::

    schema: copskin.taxel_rotations/1
    module: index_tip
    num_taxels: 30
    rotations: [[[r00, r01, r02], [..], [..]], ...]   # (N, 3, 3), taxel frame → sensor frame
    confidence: [{taxel: 0, angle_std_deg: 0.4, active_samples: 812, flagged: false}, ...]
    flagged: [..]          # taxels too rarely excited to trust (listed, not dropped)
    status: accepted       # or rejected: no mapping explained held-out torques; rotations are nominal
    ...                    # anything else (mapping parameters, residuals, the fit config)

``f_S = R_i f_T`` as in :class:`copskin.tactile.geometry.SensorArray`; :func:`apply_calibration`
returns the module's array with these rotations (``SensorArray.with_rotations``).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import yaml

from copskin.io.configs import plain
from copskin.io.files import atomic_write_text
from copskin.tactile.geometry import SensorArray

__all__ = ["ROTATIONS_SCHEMA", "save_calibration", "load_calibration", "apply_calibration"]

ROTATIONS_SCHEMA = "copskin.taxel_rotations/1"


def save_calibration(path: str | os.PathLike, module: str, rotations, *, angle_std_deg=None,
                     active_samples=None, flagged=(), extra: dict | None = None) -> Path:
    """Write calibrated rotations ``(N, 3, 3)`` (atomically) with their per-taxel confidence."""
    R = np.asarray(rotations, dtype=np.float64)
    if R.ndim != 3 or R.shape[1:] != (3, 3):
        raise ValueError(f"rotations: expected shape (N, 3, 3), got {R.shape}")
    n = R.shape[0]
    d = {"schema": ROTATIONS_SCHEMA, "module": module, "num_taxels": n,
         "rotations": [[[float(v) for v in row] for row in r] for r in R]}
    if angle_std_deg is not None:
        flagged_set = set(int(i) for i in flagged)
        d["confidence"] = [{"taxel": i, "angle_std_deg": float(angle_std_deg[i]),
                            "active_samples": int(active_samples[i]) if active_samples is not None else None,
                            "flagged": i in flagged_set} for i in range(n)]
    d["flagged"] = sorted(int(i) for i in flagged)
    d.update(plain(extra or {}))
    path = Path(path)
    atomic_write_text(path, yaml.safe_dump(d, sort_keys=False, default_flow_style=None, width=120))
    return path


def load_calibration(path: str | os.PathLike) -> dict:
    """Read a rotations YAML; ``rotations`` comes back as a numpy ``(N, 3, 3)`` array, checked."""
    path = Path(path)
    if not path.exists():
        raise ValueError(f"{path}: no such file")
    d = yaml.safe_load(path.read_text())
    if not isinstance(d, dict) or d.get("schema") != ROTATIONS_SCHEMA:
        raise ValueError(f"{path}: expected a mapping with schema {ROTATIONS_SCHEMA!r}")
    for key in ("module", "rotations"):
        if key not in d:
            raise ValueError(f"{path}: missing key {key!r}")
    R = np.asarray(d["rotations"], dtype=np.float64)
    if R.ndim != 3 or R.shape[1:] != (3, 3) or R.shape[0] != int(d.get("num_taxels", R.shape[0])):
        raise ValueError(f"{path}: rotations have shape {R.shape}, expected ({d.get('num_taxels')}, 3, 3)")
    if not np.isfinite(R).all():
        raise ValueError(f"{path}: rotations contain NaN or Inf")
    d["rotations"] = R
    return d


def apply_calibration(array: SensorArray, path: str | os.PathLike, *, allow_rejected: bool = False) -> SensorArray:
    """``array`` with the calibrated rotations of ``path`` (the module names must agree). A file
    whose ``status`` is ``rejected`` (``copskin calibrate fit`` found no mapping that explains
    held-out torques and kept the nominal rotations) is refused unless ``allow_rejected``."""
    d = load_calibration(path)
    if d.get("status") == "rejected" and not allow_rejected:
        raise ValueError(f"{path}: this calibration was rejected ({d.get('rejected', 'no reason recorded')}); it "
                         f"holds the nominal rotations; pass allow_rejected=True to use them anyway")
    if d["module"] != array.name:
        raise ValueError(f"{path}: calibration is for module {d['module']!r}, not {array.name!r}")
    if d["rotations"].shape[0] != array.num_taxels:
        raise ValueError(f"{path}: {d['rotations'].shape[0]} rotations for {array.num_taxels} taxels")
    return array.with_rotations(d["rotations"])
