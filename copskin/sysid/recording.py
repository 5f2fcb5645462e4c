"""Probe plans and recordings of played-back probes as HDF5 files (the project's one schema).

Layout (``docs/sysid.md``): the project's one schema, :mod:`copskin.io.recording` (which opens,
reads and atomically writes it; ``docs/recording.md``):

* row-aligned root datasets, one row per sample: ``time`` ``(N,)`` s, ``q_target`` ``(N, 16)``
  rad (commanded joint targets) and, in a recording, ``q`` ``(N, 16)`` rad (measured joint
  angles); each with ``units`` and ``doc`` attributes. Other datasets (``tau``, ``taxels`` ...)
  may be present and are ignored. A reader takes the shortest of the three as the row count
  (an append-only writer killed mid-flush leaves equal or one-row-longer datasets).
* root attributes: ``schema = "copskin.recording/1"``, ``joint_names`` (the column order; the
  canonical order when written here), ``probe_config`` and ``probe_segments`` (YAML text of
  :class:`~copskin.sysid.probes.ProbeConfig` and the segment list), ``kp``, ``kv`` (the gains
  the hand plays the plan with), optional ``plan_start`` (the recording's ``time`` at which the
  plan's clock read 0; default the first row's time, so Unix time stamps work as recorded) and
  optional ``hand_config`` (YAML of a ``HandConfig``: the hand's mounting, for the replay).

:func:`read_recording` checks what it reads: missing datasets or attributes, wrong or missing
joint names (a permutation of the canonical names is reordered), non-finite values, time that
does not increase, gaps longer than ``max_gap`` times the median sample period, and segments
outside the recorded time all raise ``ValueError`` naming the problem.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from copskin.io.recording import SCHEMA, attr_value, complete_rows, open_read, write_atomic, write_dataset
from copskin.robot.hand_data import JOINT_NAMES

from .probes import ProbeConfig, ProbePlan, Segment

__all__ = ["SysidRecording", "write_plan", "write_recording", "read_recording", "SCHEMA"]


@dataclass
class SysidRecording:
    """A plan (``q`` is None) or a recording of it. ``time`` is on the plan's clock (s, first
    plan target at 0); ``q_target``, ``q`` ``(N, 16)`` rad in canonical joint order."""

    time: np.ndarray
    q_target: np.ndarray
    q: np.ndarray | None
    segments: list[Segment]
    kp: float
    kv: float
    probe_config: ProbeConfig | None = None
    hand_config: dict | None = None
    attrs: dict = field(default_factory=dict)

    @classmethod
    def from_plan(cls, plan: ProbePlan) -> "SysidRecording":
        return cls(plan.time.copy(), plan.q_target.copy(), None, list(plan.segments), plan.config.kp,
                   plan.config.kv, plan.config)

    def probed_joints(self) -> tuple[str, ...]:
        """Joints that some segment probes, canonical order."""
        s = {j for seg in self.segments for j in seg.joints}
        return tuple(j for j in JOINT_NAMES if j in s)


def _write(path, rec: SysidRecording) -> None:
    with write_atomic(path) as f:
        f.attrs["schema"] = SCHEMA
        f.attrs["joint_names"] = list(JOINT_NAMES)
        f.attrs["kp"], f.attrs["kv"] = float(rec.kp), float(rec.kv)
        f.attrs["probe_segments"] = yaml.safe_dump([s.to_dict() for s in rec.segments], sort_keys=False)
        if rec.probe_config is not None:
            f.attrs["probe_config"] = yaml.safe_dump(rec.probe_config.to_dict(), sort_keys=False)
        if rec.hand_config is not None:
            f.attrs["hand_config"] = yaml.safe_dump(rec.hand_config, sort_keys=False)
        for k, v in rec.attrs.items():
            f.attrs[k] = v
        for name, arr, units, doc in (("time", rec.time, "s", "plan clock"),
                                      ("q_target", rec.q_target, "rad", "commanded joint targets"),
                                      ("q", rec.q, "rad", "measured joint angles")):
            if arr is not None:
                write_dataset(f, name, np.asarray(arr, dtype=np.float64), units, "", doc)


def write_plan(path, plan: ProbePlan) -> None:
    """Write a probe plan (``time``, ``q_target``, attributes) atomically."""
    _write(path, SysidRecording.from_plan(plan))


def write_recording(path, rec: SysidRecording) -> None:
    """Write a recording (``q`` required) atomically; ``rec.attrs`` become root attributes."""
    if rec.q is None:
        raise ValueError("rec.q: expected measured joint angles (N, 16) in a recording")
    _validate(rec.time, rec.q_target, rec.q, rec.segments, 5.0)
    _write(path, rec)


def _text(v) -> str:
    return str(attr_value(v))


def _first_bad(arr: np.ndarray) -> int:
    bad = ~np.isfinite(arr.reshape(len(arr), -1)).all(axis=1)
    return int(np.argmax(bad)) if bad.any() else -1


def _validate(time, q_target, q, segments, max_gap: float) -> None:
    n = len(time)
    if n < 2:
        raise ValueError(f"time: expected at least 2 samples, got {n}")
    for name, arr in (("time", time), ("q_target", q_target), ("q", q)):
        if arr is None:
            continue
        if arr.shape[0] != n or (name != "time" and arr.shape[1:] != (16,)):
            raise ValueError(f"{name}: expected shape ({n},{'' if name == 'time' else ' 16'}), got {arr.shape}")
        i = _first_bad(arr)
        if i >= 0:
            raise ValueError(f"{name}: non-finite value (NaN or inf) at row {i}")
    dt = np.diff(time)
    if np.any(dt <= 0):
        i = int(np.argmax(dt <= 0))
        raise ValueError(f"time: expected strictly increasing time stamps; row {i + 1} ({time[i + 1]:.6f} s) "
                         f"does not follow row {i} ({time[i]:.6f} s)")
    med = float(np.median(dt))
    if np.any(dt > max_gap * med):
        i = int(np.argmax(dt > max_gap * med))
        raise ValueError(f"time: gap of {dt[i]:.4f} s after row {i} (t = {time[i]:.4f} s), more than "
                         f"max_gap={max_gap} times the median period {med:.4f} s")
    for s in segments:
        if s.joints and any(j not in JOINT_NAMES for j in s.joints):
            raise ValueError(f"probe_segments: unknown joint(s) in {s.joints}; expected names from {JOINT_NAMES}")
        if not (s.start <= s.body_start < s.end):
            raise ValueError(f"probe_segments: expected start <= body_start < end, got {s}")
        if s.start < time[0] - 1e-9 or s.end > time[-1] + med + 1e-9:
            raise ValueError(f"probe_segments: segment {s.kind} {s.joints} [{s.start:.3f}, {s.end:.3f}] s lies "
                             f"outside the recorded time [{time[0]:.3f}, {time[-1]:.3f}] s")


def read_recording(path, *, require_q: bool = True, max_gap: float = 5.0) -> SysidRecording:
    """Read and check a plan or recording (see the module docstring for what is checked).

    Args:
        path: the ``.h5`` file.
        require_q: raise if the measured ``q`` is missing (a plan, not a recording).
        max_gap: the largest sample interval accepted, in multiples of the median.
    """
    path = Path(path)
    with open_read(path) as f:
        need = ("time", "q_target") + (("q",) if require_q else ())
        missing = [k for k in need if k not in f]
        if missing:
            raise ValueError(f"{path}: missing dataset(s) {missing}; a sysid recording holds time, q_target and q")
        if "joint_names" not in f.attrs:
            raise ValueError(f"{path}: missing the joint_names attribute (joint order of q and q_target)")
        names = [_text(n) for n in f.attrs["joint_names"]]
        unknown = [n for n in names if n not in JOINT_NAMES]
        lacking = [n for n in JOINT_NAMES if n not in names]
        if unknown or lacking or len(names) != len(set(names)):
            raise ValueError(f"{path}: joint_names {names} are not the 16 canonical joints "
                             f"(unknown {unknown}, missing {lacking}); expected {list(JOINT_NAMES)}")
        keys = ["time", "q_target"] + (["q"] if "q" in f else [])
        rows = complete_rows(f, keys)
        data = {k: np.asarray(f[k][:rows], dtype=np.float64) for k in keys}
        attrs = {k: (f.attrs[k]) for k in f.attrs}
    order = [names.index(j) for j in JOINT_NAMES]
    for k in ("q_target", "q"):
        if k in data:
            if data[k].ndim != 2 or data[k].shape[1] != 16:
                raise ValueError(f"{k}: expected shape (rows, 16), got {data[k].shape}")
            data[k] = data[k][:, order]
    time = data["time"]
    if time.ndim != 1:
        raise ValueError(f"time: expected shape (rows,), got {time.shape}")
    if len(time) and np.isfinite(time[0]):
        time = time - float(attrs.get("plan_start", time[0]))
    try:
        seg_list = yaml.safe_load(_text(attrs["probe_segments"])) if "probe_segments" in attrs else None
    except yaml.YAMLError as exc:
        raise ValueError(f"probe_segments: not valid YAML ({exc})") from exc
    if seg_list is None:  # a plain recording: one segment over all of it
        segments = [Segment("recording", (), float(time[0]), float(time[0]), float(time[-1]))]
    else:
        segments = [Segment.from_dict(d) for d in seg_list]
    _validate(time, data["q_target"], data.get("q"), segments, max_gap)
    cfg = ProbeConfig.from_dict(yaml.safe_load(_text(attrs["probe_config"]))) if "probe_config" in attrs else None
    hand = yaml.safe_load(_text(attrs["hand_config"])) if "hand_config" in attrs else None
    for k in ("kp", "kv"):
        if k not in attrs:
            raise ValueError(f"{path}: missing the {k} attribute (the gain the hand ran the probes with)")
    skip = {"schema", "joint_names", "probe_segments", "probe_config", "hand_config", "kp", "kv"}
    extra = {k: v for k, v in attrs.items() if k not in skip}
    return SysidRecording(time, data["q_target"], data.get("q"), segments, float(attrs["kp"]), float(attrs["kv"]),
                          cfg, hand, extra)
