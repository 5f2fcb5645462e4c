"""From a whole-hand hardware recording (``copskin.recording/1``, docs/recording.md) to one
module's calibration recording (``copskin.calibration/1``) — ``copskin calibrate export``.

The whole-hand log holds all 16 joints (canonical order, ``joint_names``) and all 368 taxels in
**module order** (``taxel_order = "modules"``: module ``m``'s taxel ``k`` at row
``offset(m) + k``, :func:`copskin.tactile.xela.module_slices`), its ``taxels`` in each module's
**sensor frame** — the decoder already applied taxel rotations ``R_i`` (the nominal ones unless
a calibration file was loaded). The calibration needs the module's readings in the **taxel
frames**, so the export

* takes the module's rows ``offset(m) .. offset(m) + N_m`` of ``taxels``;
* undoes the rotations the recording was made with: ``f_T,i = R_iᵀ f_S,i``
  (:func:`copskin.tactile.cop.sensor_to_taxel`), ``R_i`` from ``rotations`` (the
  ``copskin.xela_calibration/1`` file used when recording, a ``copskin.taxel_rotations/1``
  file, an ``(N, 3, 3)`` array, or ``None`` for the nominal geometry);
* takes the finger's four joints of ``q`` and ``tau`` by name (``joint_names``);
* keeps ``time`` (Unix seconds) and writes ``frame="taxel"``.

Checks (each a ValueError naming the file and field): the datasets exist with their units
(``rad``, ``N·m``, ``N``), ``taxels`` is in the sensor frame, the taxel order is module order,
the joint names hold the finger's joints, the module sits on the finger, the rotations are
``(N, 3, 3)`` rotations.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from copskin.io.recording import read_recording

from .dataset import CalibrationRecording, finger_joints, finger_of_module

__all__ = ["export_whole_hand", "rotations_from"]

_NEED = {"time": "s", "q": "rad", "tau": "N·m", "taxels": "N"}


def rotations_from(source, module: str) -> np.ndarray:
    """The taxel → sensor rotations ``(N, 3, 3)`` of ``module`` the recording was made with:
    ``None`` (nominal geometry), an array, or a YAML file (``copskin.xela_calibration/1`` or
    ``copskin.taxel_rotations/1``)."""
    from copskin.tactile.xela import allegro_right

    arr = allegro_right()[module]
    if source is None:
        return arr.rotations_np.copy()
    if isinstance(source, (str, os.PathLike)):
        import yaml

        text = Path(source).read_text()
        d = yaml.safe_load(text)
        fmt = d.get("format") or d.get("schema") if isinstance(d, dict) else None
        if fmt == "copskin.xela_calibration/1":
            from copskin.hardware.calibration import XelaCalibration

            cal = XelaCalibration.load(source)
            R = cal.rotations[cal.layout.slice(module)]
        elif fmt == "copskin.taxel_rotations/1":
            from .calibfile import load_calibration

            c = load_calibration(source)
            if c.get("module") != module:
                raise ValueError(f"rotations: {source} holds module {c.get('module')!r}, not {module!r}")
            R = np.asarray(c["rotations"], dtype=np.float64)
        else:
            raise ValueError(f"rotations: {source} is neither a copskin.xela_calibration/1 nor a "
                             f"copskin.taxel_rotations/1 file (format {fmt!r})")
    else:
        R = np.asarray(source, dtype=np.float64)
    if R.shape != (arr.num_taxels, 3, 3) or not np.all(np.isfinite(R)):
        raise ValueError(f"rotations: expected finite ({arr.num_taxels}, 3, 3) rotations for {module}, got {R.shape}")
    if np.abs(np.einsum("nji,njk->nik", R, R) - np.eye(3)).max() > 1e-5 or np.any(np.linalg.det(R) < 0):
        raise ValueError(f"rotations: the matrices for {module} are not rotations")
    return R


def export_whole_hand(path, finger: str, module: str, rotations=None) -> CalibrationRecording:
    """One module's calibration recording from a whole-hand recording (see the module docstring)."""
    from copskin.tactile.cop import sensor_to_taxel
    from copskin.tactile.xela import NUM_TAXELS, module_slices

    import torch

    path = os.fspath(path)
    on = finger_of_module(module)
    if finger != on:
        raise ValueError(f"finger: module {module!r} sits on the {on} finger, not {finger!r}")
    rec = read_recording(path)
    missing = [n for n in _NEED if n not in rec.data]
    if missing:
        raise ValueError(f"{path}: missing datasets {missing} (a whole-hand recording needs time, q, tau, taxels)")
    for n, u in _NEED.items():
        if rec.units.get(n, "") != u:
            raise ValueError(f"{path}: dataset {n!r} has units {rec.units.get(n)!r}, expected {u!r}")
    frame = str(rec.frames.get("taxels", ""))
    if frame != "sensor":
        raise ValueError(f"{path}: 'taxels' frame is {frame!r}; expected 'sensor' (each module's sensor frame)")
    order = rec.attrs.get("taxel_order", "modules")
    if order != "modules":
        raise ValueError(f"{path}: taxel_order is {order!r}; only module order ('modules') is supported")
    taxels = np.asarray(rec["taxels"], dtype=np.float64)
    if taxels.ndim != 3 or taxels.shape[1:] != (NUM_TAXELS, 3):
        raise ValueError(f"{path}: 'taxels' has shape {taxels.shape}; expected (rows, {NUM_TAXELS}, 3)")
    names = list(rec.joint_names)
    joints = finger_joints(finger)
    absent = [j for j in joints if j not in names]
    if absent:
        raise ValueError(f"{path}: joint_names lack {absent} (got {names})")
    cols = [names.index(j) for j in joints]
    q = np.asarray(rec["q"], dtype=np.float64)
    tau = np.asarray(rec["tau"], dtype=np.float64)
    if q.ndim != 2 or q.shape[1] != len(names) or tau.shape != q.shape:
        raise ValueError(f"{path}: q {q.shape} and tau {tau.shape} must be (rows, {len(names)})")
    R = rotations_from(rotations, module)
    f_s = taxels[:, module_slices()[module]]
    f_t = sensor_to_taxel(torch.from_numpy(np.ascontiguousarray(f_s)), torch.from_numpy(R)).numpy()
    src = rotations if isinstance(rotations, (str, os.PathLike)) else ("nominal" if rotations is None else "array")
    out = CalibrationRecording(q=q[:, cols].copy(), tau=tau[:, cols].copy(), taxel_forces=f_t,
                               time=np.asarray(rec["time"], dtype=np.float64), module=module, finger=finger,
                               attrs={"source": f"copskin calibrate export {path}",
                                      "recording_rotations": str(src)})
    return out.validate()
