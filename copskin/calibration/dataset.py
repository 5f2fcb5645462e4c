"""The single-finger calibration recording (HDF5) and its validating loader.

Schema ``copskin.calibration/1`` (docs/calibration.md), row ``t`` of every dataset is frame ``t``:

=================  ============  =====  ==============================================================
dataset            shape         units  meaning
=================  ============  =====  ==============================================================
``q``              ``(T, 4)``    rad    joint angles of the finger, joints in ``joint_names`` order
``tau``            ``(T, 4)``    N·m    joint torques the actuators apply (gravity included)
``taxel_forces``   ``(T, N, 3)`` N      raw taxel forces, each in its own taxel frame (tared, gained)
``time``           ``(T,)``      s      timestamps, non-decreasing
``tau_tare``       ``(T, 4)``    N·m    optional: torque at the same pose without contact
=================  ============  =====  ==============================================================

Root attributes: ``schema``, ``hand`` (model name), ``finger``, ``module`` (module name in the
tactile core), ``side`` (``"right"``/``"left"``), ``joint_names`` (the finger's four canonical
joint names). Each dataset carries ``units``, ``frame`` and ``doc`` attributes as in the
whole-hand recording schema (docs/recording.md). ``taxels`` is accepted as another name for
``taxel_forces`` (DESIGN.md's schema name), but the frame must then be ``"taxel"``.

:func:`load_recording` checks every field and raises ``ValueError`` naming the file, the field
and what was expected; :func:`save_recording` writes through a temporary file and renames it.
Opening, attribute decoding and the atomic write are :mod:`copskin.io.recording`'s (the one
recording schema's low-level module); this module adds the calibration checks.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from copskin.io.recording import attr_value, open_read, write_atomic, write_dataset
from copskin.robot.hand_data import FINGERS, MODULE_PLACEMENTS

__all__ = ["SCHEMA", "CalibrationRecording", "save_recording", "load_recording", "finger_of_module",
           "finger_joints", "UNITS"]

SCHEMA = "copskin.calibration/1"
UNITS = {"q": "rad", "tau": "N*m", "taxel_forces": "N", "time": "s", "tau_tare": "N*m"}
_UNIT_ALIASES = {"N*m": {"N*m", "N·m", "Nm", "N m"}, "rad": {"rad"}, "N": {"N"}, "s": {"s"}}
_FRAMES = {"q": "", "tau": "", "taxel_forces": "taxel", "time": "", "tau_tare": ""}
_DOCS = {"q": "joint angles", "tau": "joint torques applied by the actuators (gravity included)",
         "taxel_forces": "raw taxel forces in each taxel's own frame", "time": "timestamps",
         "tau_tare": "joint torques at the same pose without contact"}
#: plausibility bounds that catch unit mistakes (degrees for radians, mN·m, counts for newtons)
_MAX_ABS = {"q": 2 * math.pi, "tau": 10.0, "taxel_forces": 50.0, "tau_tare": 10.0}


def finger_of_module(module: str) -> str:
    """The finger whose chain carries ``module`` (``"index_tip"`` → ``"index"``); palm modules
    sit on no finger and cannot be calibrated from finger torques."""
    if module not in MODULE_PLACEMENTS:
        raise ValueError(f"module: unknown module {module!r}; expected one of {sorted(MODULE_PLACEMENTS)}")
    link = MODULE_PLACEMENTS[module].link
    for f in FINGERS:
        if link.startswith(f + "_"):
            return f
    raise ValueError(f"module: {module!r} sits on the {link}, not on a finger; joint torques of a finger "
                     f"cannot calibrate it")


def finger_joints(finger: str) -> tuple[str, ...]:
    if finger not in FINGERS:
        raise ValueError(f"finger: expected one of {FINGERS}, got {finger!r}")
    return tuple(f"{finger}_{k}" for k in range(4))


@dataclass
class CalibrationRecording:
    """One calibration recording in memory (numpy float64; see the module docstring)."""

    q: np.ndarray
    tau: np.ndarray
    taxel_forces: np.ndarray
    time: np.ndarray
    module: str
    finger: str
    hand: str = "allegro_right_xela"
    side: str = "right"
    tau_tare: np.ndarray | None = None
    attrs: dict = field(default_factory=dict)
    source: str = "<memory>"

    @property
    def num_frames(self) -> int:
        return int(self.q.shape[0])

    @property
    def num_taxels(self) -> int:
        return int(self.taxel_forces.shape[1])

    @property
    def joint_names(self) -> tuple[str, ...]:
        return finger_joints(self.finger)

    def validate(self) -> "CalibrationRecording":
        """Check shapes, finiteness, plausible units and names; raise ``ValueError`` saying
        exactly what is wrong (and where). Returns ``self``."""
        src = self.source
        if self.finger != finger_of_module(self.module):
            raise ValueError(f"{src}: attribute finger={self.finger!r} but module {self.module!r} sits on the "
                             f"{finger_of_module(self.module)} finger")
        from copskin.tactile.xela import allegro_right

        n_expected = allegro_right()[self.module].num_taxels
        T = None
        for name in ("q", "tau", "taxel_forces", "time", "tau_tare"):
            x = getattr(self, name)
            if x is None:
                continue
            want = {"q": (4,), "tau": (4,), "taxel_forces": (n_expected, 3), "time": (), "tau_tare": (4,)}[name]
            if x.ndim != 1 + len(want) or tuple(x.shape[1:]) != want:
                shape = "(T" + "".join(f", {w}" for w in want) + ")"
                raise ValueError(f"{src}: dataset {name!r} has shape {tuple(x.shape)}, expected {shape}"
                                 + (f" ({n_expected} taxels of module {self.module})" if name == "taxel_forces" else ""))
            T = x.shape[0] if T is None else T
            if x.shape[0] != T:
                raise ValueError(f"{src}: dataset {name!r} has {x.shape[0]} rows but 'q' has {T}; "
                                 f"all datasets must be row-aligned")
            bad = ~np.isfinite(x)
            if bad.any():
                rows = np.unique(np.nonzero(bad)[0])
                raise ValueError(f"{src}: dataset {name!r} contains {int(bad.sum())} NaN/Inf values "
                                 f"(first in rows {rows[:5].tolist()}); drop or repair those frames")
            if name in _MAX_ABS and x.size and np.abs(x).max() > _MAX_ABS[name]:
                raise ValueError(f"{src}: dataset {name!r} reaches |{np.abs(x).max():.4g}|, implausible in "
                                 f"{UNITS[name]} (limit {_MAX_ABS[name]}); check its units")
        if T == 0:
            raise ValueError(f"{src}: the recording has no frames")
        if np.any(np.diff(self.time) < 0):
            i = int(np.nonzero(np.diff(self.time) < 0)[0][0])
            raise ValueError(f"{src}: dataset 'time' decreases at row {i + 1}; expected non-decreasing seconds")
        if self.side not in ("right", "left"):
            raise ValueError(f"{src}: attribute side={self.side!r}, expected 'right' or 'left'")
        return self


def save_recording(rec: CalibrationRecording, path: str | os.PathLike) -> Path:
    """Write ``rec`` to ``path`` (HDF5, schema above) through a temporary file, then rename."""
    rec.validate()
    path = Path(path)
    with write_atomic(path) as fh:
        fh.attrs["schema"] = SCHEMA
        for k in ("hand", "finger", "module", "side"):
            fh.attrs[k] = getattr(rec, k)
        fh.attrs["joint_names"] = list(rec.joint_names)
        for k, v in rec.attrs.items():
            fh.attrs[k] = v
        for name in ("q", "tau", "taxel_forces", "time", "tau_tare"):
            x = getattr(rec, name)
            if x is not None:
                write_dataset(fh, name, np.asarray(x, dtype=np.float64), UNITS[name], _FRAMES[name], _DOCS[name],
                              compression="gzip", compression_opts=1)
    return path


def _attr(fh, name, src, default=None):
    if name in fh.attrs:
        return attr_value(fh.attrs[name])
    if default is not None:
        return default
    raise ValueError(f"{src}: missing root attribute {name!r} (expected {name!r} = "
                     + {"module": "the module name, e.g. 'index_tip'", "finger": "'index'|'middle'|'ring'|'thumb'"}
                     .get(name, "a string") + ")")


def load_recording(path: str | os.PathLike) -> CalibrationRecording:
    """Read and validate a calibration recording; errors name the file, field and problem."""
    path = Path(path)
    src = str(path)
    with open_read(path) as fh:
        schema = _attr(fh, "schema", src, default=SCHEMA)
        if schema != SCHEMA:
            raise ValueError(f"{src}: schema {schema!r}; expected {SCHEMA!r} (a single-finger calibration "
                             f"recording, see docs/calibration.md)")
        module = _attr(fh, "module", src)
        finger = _attr(fh, "finger", src, default=None) if "finger" in fh.attrs else finger_of_module(module)
        data = {}
        for name in ("q", "tau", "taxel_forces", "time", "tau_tare"):
            key = name
            if name == "taxel_forces" and name not in fh and "taxels" in fh:
                key = "taxels"
            if key not in fh:
                if name == "tau_tare":
                    continue
                raise ValueError(f"{src}: missing dataset {name!r} (expected {UNITS[name]}, see docs/calibration.md)")
            ds = fh[key]
            units = str(attr_value(ds.attrs.get("units", UNITS[name])))
            if units not in _UNIT_ALIASES[UNITS[name]]:
                raise ValueError(f"{src}: dataset {key!r} has units {units!r}, expected {UNITS[name]!r}")
            frame = str(attr_value(ds.attrs.get("frame", _FRAMES[name])))
            if name == "taxel_forces" and frame != "taxel":
                raise ValueError(f"{src}: dataset {key!r} is in the {frame!r} frame; calibration needs raw "
                                 f"forces in each taxel's own frame (frame='taxel')")
            data[name] = np.asarray(ds[()], dtype=np.float64)
        if "joint_names" in fh.attrs:
            names = [str(n) for n in attr_value(fh.attrs["joint_names"])]
            if tuple(names) != finger_joints(finger):
                raise ValueError(f"{src}: attribute joint_names={names}, expected {list(finger_joints(finger))} "
                                 f"(the {finger} finger in canonical order)")
        extra = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in fh.attrs.items()
                 if k not in ("schema", "hand", "finger", "module", "side", "joint_names")}
        rec = CalibrationRecording(q=data["q"], tau=data["tau"], taxel_forces=data["taxel_forces"],
                                   time=data["time"], module=module, finger=finger,
                                   hand=_attr(fh, "hand", src, default="allegro_right_xela"),
                                   side=_attr(fh, "side", src, default="right"), tau_tare=data.get("tau_tare"),
                                   attrs=extra, source=src)
    return rec.validate()
