"""The one HDF5 recording schema (``copskin.recording/1``, docs/recording.md) at the lowest level:
how a recording is laid out, opened, read back and written atomically. Hardware logs
(:mod:`copskin.hardware.recorder`), sysid probe plans and recordings
(:mod:`copskin.sysid.recording`) and single-finger calibration recordings
(:mod:`copskin.calibration.dataset`) all go through it and add only their own checks.

Layout: row-aligned datasets at the root, one row per sample, each named by what it holds
(``time``, ``q``, ``q_target``, ``tau``, ``taxels`` ...) with ``units``, ``frame`` and ``doc``
attributes (:class:`Field`); root attributes ``schema``, ``joint_names`` (the column order of
joint datasets) and any metadata. An append-only writer killed mid-flush leaves datasets of
equal or one-row-different length, so a reader's complete rows are the shortest dataset's
(:func:`complete_rows`).

Functions: :func:`open_read` (SWMR read mode for files an append-only writer holds, plain mode
otherwise; missing or unreadable files raise ``ValueError``), :func:`attr_value` (HDF5
attribute → str / list / Python scalar), :func:`write_dataset`, :func:`write_atomic` (an
``h5py.File`` on a temporary file renamed onto the target when the block succeeds),
:func:`read_recording` → :class:`Recording` (every dataset's complete rows, units, frames,
root attributes).
"""

from __future__ import annotations

import os
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np

from .files import atomic_path

__all__ = ["SCHEMA", "Field", "Recording", "open_read", "attr_value", "complete_rows", "write_dataset",
           "write_atomic", "read_recording"]

SCHEMA = "copskin.recording/1"


@dataclass(frozen=True)
class Field:
    """One dataset: ``shape`` per row, numpy ``dtype``, ``units`` and ``frame`` (free text)."""

    shape: tuple = ()
    dtype: str = "float64"
    units: str = ""
    frame: str = ""
    doc: str = ""


@dataclass
class Recording:
    """A recording read back: ``data`` name → array ``(rows, ...)``, ``attrs`` root attributes,
    ``units`` / ``frames`` name → the dataset's ``units`` / ``frame`` attribute, ``rows`` the
    complete rows."""

    data: dict
    attrs: dict
    units: dict
    rows: int
    frames: dict = field(default_factory=dict)

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(self.attrs.get("joint_names", ()))

    def __getitem__(self, name: str) -> np.ndarray:
        return self.data[name]


def attr_value(v):
    """An HDF5 attribute as plain Python: bytes → str, arrays → lists (of str for byte
    strings), numpy scalars → Python scalars."""
    if isinstance(v, bytes):
        return v.decode()
    if isinstance(v, np.ndarray):
        return [x.decode() if isinstance(x, bytes) else x for x in v.tolist()]
    if isinstance(v, np.str_):
        return str(v)
    return v.item() if isinstance(v, np.generic) else v


def open_read(path):
    """``h5py.File`` of ``path`` for reading: SWMR mode first (a file an append-only writer may
    still hold), plain mode for files written without it. ``ValueError`` when there is no such
    file or it is not readable HDF5."""
    import h5py

    path = os.fspath(path)
    if not os.path.isfile(path):
        raise ValueError(f"path: no recording at {path} (no such file)")
    try:
        return h5py.File(path, "r", libver="latest", swmr=True)
    except (OSError, ValueError):
        try:
            return h5py.File(path, "r")
        except OSError as exc:
            raise ValueError(f"path: {path} is not a readable HDF5 file ({exc})") from exc


def complete_rows(f, names=None) -> int:
    """The complete rows of open file ``f``: the shortest of its root datasets (or of ``names``)."""
    import h5py

    names = [k for k in f.keys() if isinstance(f[k], h5py.Dataset)] if names is None else list(names)
    return min((f[n].shape[0] for n in names), default=0)


def write_dataset(f, name: str, data, units: str = "", frame: str = "", doc: str = "", **kw):
    """Create dataset ``name`` of ``data`` in open file ``f`` with its ``units``, ``frame`` and
    ``doc`` attributes (``kw`` go to ``create_dataset``, e.g. compression); returns it."""
    ds = f.create_dataset(name, data=data, **kw)
    ds.attrs["units"], ds.attrs["frame"], ds.attrs["doc"] = units, frame, doc
    return ds


@contextmanager
def write_atomic(path):
    """``with write_atomic(path) as f:`` — ``f`` an ``h5py.File`` on a temporary file in
    ``path``'s folder, flushed, closed and renamed onto ``path`` when the block succeeds (removed
    when it raises): a reader never sees a half-written recording."""
    import h5py

    with atomic_path(path) as tmp:
        with h5py.File(tmp, "w") as f:
            yield f
            f.flush()


def read_recording(path, fields=None, schema: str | None = SCHEMA) -> Recording:
    """Read a recording (also one whose writer was killed: SWMR read mode, rows = the shortest
    dataset). ``fields`` limits which datasets are loaded; ``schema`` (None: any) is checked
    against the root ``schema`` attribute."""
    with open_read(path) as f:
        if schema is not None and attr_value(f.attrs.get("schema")) != schema:
            raise ValueError(f"path: {os.fspath(path)} is not a {schema} recording")
        names = list(f.keys()) if fields is None else list(fields)
        unknown = [n for n in names if n not in f]
        if unknown:
            raise ValueError(f"fields: {unknown} not in {os.fspath(path)}")
        rows = complete_rows(f)
        data = {n: f[n][:rows] for n in names}
        units = {n: attr_value(f[n].attrs.get("units", "")) for n in names}
        frames = {n: attr_value(f[n].attrs.get("frame", "")) for n in names}
        attrs = {k: attr_value(v) for k, v in f.attrs.items()}
    return Recording(data, attrs, units, rows, frames)
