"""Append-only, crash-safe HDF5 recordings (the project's one recording schema) and a reader.

A recording is one HDF5 file of row-aligned datasets at the root, one row per step, each
named by what it holds (``time``, ``q``, ``q_target``, ``tau``, ``action``, ``counts``,
``taxels``, ``cop_force``, ...), with ``units`` and ``frame`` attributes, plus root attributes
``schema``, ``joint_names`` (canonical order), ``module_names``, ``module_offsets``,
``taxel_order`` and any user metadata. The schema is documented in ``docs/recording.md``.

Crash safety: the file is written in HDF5's single-writer/multiple-reader mode (SWMR,
``libver="latest"``), which orders metadata writes so the file on disk is always a valid
HDF5 file. Rows are buffered in memory and written (every dataset resized, filled, flushed)
once per ``flush_period`` seconds, by :meth:`Recorder.append` and by a background timer, so a
process killed at any instant loses at most the last period. A reader takes the shortest
dataset length as the number of complete rows. The schema, :class:`Field`, :class:`Recording`
and :func:`read_recording` are :mod:`copskin.io.recording`'s (re-exported here). SWMR fixes the set of datasets before the
first row: declare them all up front (:func:`hardware_fields` gives the hardware set).
"""

from __future__ import annotations

import threading
import time
from pathlib import Path

import numpy as np

from ..io.recording import SCHEMA, Field, Recording, read_recording

__all__ = ["Field", "Recorder", "Recording", "read_recording", "hardware_fields", "tactile_row", "JOINT_NAMES",
           "SCHEMA"]

JOINT_NAMES = tuple(f"{f}_{k}" for f in ("index", "middle", "ring", "thumb") for k in range(4))


def hardware_fields(num_joints: int = 16, num_taxels: int = 368, num_modules: int = 18) -> dict[str, Field]:
    """The datasets of a hardware run (deployment or teleoperation), one row per step."""
    J, T, M = num_joints, num_taxels, num_modules
    return {
        "time": Field((), "float64", "s", "", "Unix time of the step"),
        "xela_seq": Field((), "int64", "", "", "sequence number of the XELA frame used"),
        "xela_time": Field((), "float64", "s", "", "server time of that frame"),
        "counts": Field((T, 3), "uint16", "counts", "taxel", "raw counts, module order"),
        "taxels": Field((T, 3), "float32", "N", "sensor", "taxel forces in each module's sensor frame"),
        "cop_force": Field((M, 3), "float32", "N", "sensor", "CoP force per module"),
        "cop_point": Field((M, 3), "float32", "m", "sensor", "CoP point per module"),
        "cop_active": Field((M,), "bool", "", "", "module in contact"),
        "q": Field((J,), "float32", "rad", "", "joint angles"),
        "tau": Field((J,), "float32", "N·m", "", "joint torques"),
        "q_target": Field((J,), "float32", "rad", "", "commanded joint targets"),
        "action": Field((J,), "float32", "", "", "policy action (before the action pipeline)"),
    }


def tactile_row(frame, cop) -> dict:
    """The tactile fields of :func:`hardware_fields` from an
    :class:`~copskin.hardware.xela.XelaFrame` and the
    :class:`~copskin.tactile.cop.CoPResult` of its 18 modules (``(18, 3)`` fields)."""
    return {"xela_seq": frame.seq, "xela_time": frame.time, "counts": frame.counts, "taxels": frame.forces,
            "cop_force": cop.force.detach().cpu().numpy(), "cop_point": cop.point.detach().cpu().numpy(),
            "cop_active": cop.active.detach().cpu().numpy()}


class Recorder:
    """Writer of one recording.

    Args:
        path: the ``.h5`` file (created; an existing file is an error unless ``overwrite``).
        fields: name → :class:`Field` (or ``(shape, dtype)``); every row must give them all.
        flush_period: seconds between flushes (> 0).
        joint_names: stored as the ``joint_names`` attribute (default canonical order).
        attrs: extra root attributes (strings, numbers or lists of them); ``module_names``
            (the 18 XELA modules) and ``taxel_order = "modules"`` are set unless given.
        overwrite: replace an existing file.
    """

    def __init__(self, path, fields: dict, flush_period: float = 0.5, joint_names=JOINT_NAMES,
                 attrs: dict | None = None, overwrite: bool = False, chunk_rows: int = 64):
        import h5py

        if not fields:
            raise ValueError("fields: expected at least one dataset")
        if not (flush_period > 0 and np.isfinite(flush_period)):
            raise ValueError(f"flush_period: expected a positive number of seconds, got {flush_period}")
        self.path = Path(path)
        if self.path.exists() and not overwrite:
            raise ValueError(f"path: {self.path} exists (pass overwrite=True to replace it)")
        self.fields = {k: (v if isinstance(v, Field) else Field(tuple(v[0]), str(v[1]))) for k, v in fields.items()}
        for k, f in self.fields.items():
            if not k.isidentifier():
                raise ValueError(f"fields: dataset name {k!r} is not an identifier")
            np.dtype(f.dtype)
        self.flush_period = float(flush_period)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = h5py.File(self.path, "w", libver="latest")
        root = self._file.attrs
        root["schema"] = SCHEMA
        root["joint_names"] = [str(j) for j in joint_names]
        root["created_unix"] = time.time()
        from ..tactile.xela import module_names

        attrs = {"module_names": list(module_names()), "taxel_order": "modules", **(attrs or {})}
        for k, v in attrs.items():
            root[k] = v
        self._ds = {}
        for k, f in self.fields.items():
            ds = self._file.create_dataset(k, shape=(0, *f.shape), maxshape=(None, *f.shape), dtype=f.dtype,
                                           chunks=(chunk_rows, *f.shape))
            ds.attrs["units"], ds.attrs["frame"], ds.attrs["doc"] = f.units, f.frame, f.doc
            self._ds[k] = ds
        self._file.swmr_mode = True
        self.rows = 0
        self._buf: list[dict] = []
        self._lock = threading.Lock()
        self._last_flush = time.monotonic()
        self._closed = False
        self._stop = threading.Event()
        self._timer = threading.Thread(target=self._flush_timer, name="recorder-flush", daemon=True)
        self._timer.start()

    def append(self, **row) -> None:
        """Add one row; every declared field must be given, with its declared shape."""
        missing = [k for k in self.fields if k not in row]
        extra = [k for k in row if k not in self.fields]
        if missing or extra:
            raise ValueError(f"append: missing fields {missing}, undeclared fields {extra}")
        clean = {}
        for k, f in self.fields.items():
            a = np.asarray(row[k], dtype=f.dtype)
            if a.shape != f.shape:
                raise ValueError(f"append {k}: expected shape {f.shape}, got {a.shape}")
            clean[k] = a
        with self._lock:
            if self._closed:
                raise ValueError("append: the recorder is closed")
            self._buf.append(clean)
            due = time.monotonic() - self._last_flush >= self.flush_period
        if due:
            self.flush()

    def flush(self) -> None:
        """Write the buffered rows to every dataset and flush the file."""
        with self._lock:
            if self._closed:
                return
            buf, self._buf = self._buf, []
            self._last_flush = time.monotonic()
            if buf:
                n0, n1 = self.rows, self.rows + len(buf)
                for k, ds in self._ds.items():
                    ds.resize(n1, axis=0)
                    ds[n0:n1] = np.stack([r[k] for r in buf])
                self.rows = n1
            self._file.flush()

    def _flush_timer(self) -> None:
        while not self._stop.wait(self.flush_period / 2):
            if self._buf and time.monotonic() - self._last_flush >= self.flush_period:
                self.flush()

    def close(self) -> None:
        """Flush and close (idempotent)."""
        if self._closed:
            return
        self._stop.set()
        self._timer.join()
        self.flush()
        with self._lock:
            self._closed = True
            self._file.close()

    def __enter__(self) -> "Recorder":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
