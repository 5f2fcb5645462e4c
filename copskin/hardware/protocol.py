"""The XELA server protocol (hardware.md §3): parse and validate frames, and encode them.

No network here: :func:`parse_frame` turns one WebSocket text frame into a :class:`RawFrame`
or raises :class:`FrameError` with a machine-readable ``reason``; the ``encode_*`` functions
write frames the way the server does (the emulator uses them).

Two formats, detected per frame:

* **per-module** — ``{"message": seq, "time": t, "sensors": S, "<key>": {"data": "7ED9,...",
  "taxels": N, "model": ..., "calibrated": null | [3N floats]}, ...}``; each sensor key maps to
  one module through :attr:`Layout.sensor_keys` (default: the XELA module id as an integer,
  ``"13"`` → ``index_tip``, ``"1"`` → ``thumb_middle``);
* **whole-hand** — a single sensor object with ``taxels: 368`` holding ``integer`` (1104
  counts) and/or ``data`` (the same counts as hex, possibly with raw newlines), optional
  ``calibrated`` (1104 floats), ``temp``, ``handedness``, ``ups``; top-level ``type``,
  ``version``, ``sendtime`` and any other non-integer key are ignored. Stream position ``s``
  is taxel ``stream_order()[s]`` (the explicit index map of :mod:`copskin.tactile.xela`).

Counts are ``(x, y, z)`` uint16 per taxel. Output arrays are in **module order**: the 18
modules of :data:`copskin.tactile.xela.MODULES` concatenated, taxel ``k`` of module ``m`` at
row ``Layout.offsets[m] + k`` (368 rows for the whole hand).

Validation (every frame): size ≤ ``max_bytes``; text; JSON (raw control characters inside
strings are tolerated, as real servers send them); an object; ``message`` a non-negative
integer (or ``"Welcome"``: :func:`parse_frame` returns ``None``); ``time`` a finite number;
per sensor: ``taxels`` the module's count, counts present (``integer`` preferred, else
``data``), hex tokens of 1–4 digits, exactly ``3 × taxels`` values in [0, 65535]; a
``calibrated`` list, when not null, of ``3 × taxels`` finite numbers.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass

import numpy as np

from ..tactile import xela

__all__ = ["REJECT_REASONS", "FrameError", "Layout", "RawFrame", "parse_frame", "welcome_frame",
           "encode_whole", "encode_modules", "WHOLE_HAND_MODELS", "DEFAULT_MAX_BYTES"]

WHOLE_HAND_MODELS = {"right": "XR23AHRCPP", "left": "XR23AHLCPP"}
DEFAULT_MAX_BYTES = 1 << 20  # a whole-hand frame with every optional field is ~40 kB

#: every reason a frame can be rejected for, in the order the checks run
REJECT_REASONS = ("oversized", "not_text", "not_json", "not_object", "missing_key", "bad_type",
                  "non_finite", "out_of_range", "unknown_sensor", "missing_sensor", "sensor_count",
                  "bad_hex", "bad_length")

_HEX_TOKEN = re.compile(r"[0-9A-Fa-f]{1,4}")
_SEP = re.compile(r"[\s,]+")


class FrameError(ValueError):
    """A rejected frame; ``reason`` is one of :data:`REJECT_REASONS`."""

    def __init__(self, reason: str, detail: str):
        assert reason in REJECT_REASONS, reason
        super().__init__(f"{reason}: {detail}")
        self.reason = reason


@dataclass(frozen=True, eq=False)
class Layout:
    """Where each module's taxels sit in module order, and how the server names them.

    ``names``, ``module_ids``, ``models``, ``counts`` per module; ``offsets[m]`` the first row
    of module ``m``; ``stream_perm (T,)`` int64: module-order row ``r`` is stream position
    ``stream_perm[r]`` (built from :func:`copskin.tactile.xela.stream_indices`);
    ``sensor_keys``: per-module-format sensor key → module name.
    """

    names: tuple[str, ...]
    module_ids: tuple[str, ...]
    models: tuple[str, ...]
    counts: tuple[int, ...]
    offsets: tuple[int, ...]
    stream_perm: np.ndarray
    sensor_keys: dict

    @property
    def num_taxels(self) -> int:
        return int(sum(self.counts))

    def slice(self, name: str) -> slice:
        """Rows of module ``name`` in module order."""
        try:
            m = self.names.index(name)
        except ValueError:
            raise ValueError(f"name: unknown module {name!r}; expected one of {self.names}") from None
        return slice(self.offsets[m], self.offsets[m] + self.counts[m])

    def split(self, x) -> dict:
        """Module-order rows ``(..., T, k)`` → name → ``(..., N_m, k)`` views."""
        return {n: x[..., self.slice(n), :] for n in self.names}

    @classmethod
    def allegro_right(cls, sensor_keys: dict | None = None) -> "Layout":
        """The 18 modules of the right Allegro hand (:data:`copskin.tactile.xela.MODULES`).
        ``sensor_keys`` overrides the default key → name map of the per-module format."""
        arrays = xela.allegro_right()
        names = tuple(arrays)
        ids = tuple(a.module_id for a in arrays.values())
        counts = tuple(a.num_taxels for a in arrays.values())
        offsets = tuple(int(o) for o in np.cumsum((0,) + counts[:-1]))
        idx = xela.stream_indices()
        perm = np.concatenate([idx[n] for n in names]).astype(np.int64)
        if sorted(perm.tolist()) != list(range(len(perm))):
            raise ValueError("stream_indices: not a permutation of the stream positions")
        perm.setflags(write=False)
        keys = {str(int(i)): n for n, i in zip(names, ids)} if sensor_keys is None else dict(sensor_keys)
        unknown = [n for n in keys.values() if n not in names]
        if unknown:
            raise ValueError(f"sensor_keys: unknown module names {unknown}")
        return cls(names, ids, tuple(a.model for a in arrays.values()), counts, offsets, perm, keys)


@dataclass(frozen=True, eq=False)
class RawFrame:
    """One validated frame: ``seq``, server ``time`` (Unix s), ``counts (T, 3)`` uint16 and
    ``valid (T,)`` bool (taxels present in this frame) in module order, ``calibrated (T, 3)``
    float64 newtons in taxel frames or ``None``, and ``format`` (``"whole"`` | ``"module"``)."""

    seq: int
    time: float
    counts: np.ndarray
    valid: np.ndarray
    calibrated: np.ndarray | None
    format: str


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _counts(obj: dict, key: str, n: int) -> np.ndarray:
    """``(n, 3)`` uint16 counts of one sensor object."""
    if "integer" in obj and obj["integer"] is not None:
        vals = obj["integer"]
        if not isinstance(vals, list):
            raise FrameError("bad_type", f"sensor {key}: 'integer' is {type(vals).__name__}, not a list")
        try:
            arr = np.array(vals) if vals else np.zeros(0, dtype=np.int64)
        except (ValueError, TypeError, OverflowError):
            raise FrameError("bad_type", f"sensor {key}: 'integer' is not a flat list of integers") from None
        if arr.ndim != 1 or arr.dtype.kind not in "iu":
            raise FrameError("bad_type", f"sensor {key}: 'integer' holds non-integers")
    elif "data" in obj:
        data = obj["data"]
        if not isinstance(data, str):
            raise FrameError("bad_type", f"sensor {key}: 'data' is {type(data).__name__}, not a string")
        tokens = [t for t in _SEP.split(data) if t]
        bad = next((t for t in tokens if not _HEX_TOKEN.fullmatch(t)), None)
        if bad is not None:
            raise FrameError("bad_hex", f"sensor {key}: {bad[:16]!r} is not 1-4 hex digits")
        arr = np.array([int(t, 16) for t in tokens], dtype=np.int64)
    else:
        raise FrameError("missing_key", f"sensor {key}: neither 'integer' nor 'data'")
    if arr.shape[0] != 3 * n:
        raise FrameError("bad_length", f"sensor {key}: {arr.shape[0]} values, expected 3 x {n} taxels")
    if arr.size and (arr.min() < 0 or arr.max() > 0xFFFF):
        raise FrameError("out_of_range", f"sensor {key}: counts outside [0, 65535]")
    return arr.astype(np.uint16).reshape(n, 3)


def _calibrated(obj: dict, key: str, n: int) -> np.ndarray | None:
    cal = obj.get("calibrated")
    if cal is None:
        return None
    if not isinstance(cal, list) or not all(_is_number(v) for v in cal):
        raise FrameError("bad_type", f"sensor {key}: 'calibrated' is not null or a list of numbers")
    if len(cal) != 3 * n:
        raise FrameError("bad_length", f"sensor {key}: 'calibrated' has {len(cal)} values, expected {3 * n}")
    arr = np.asarray(cal, dtype=np.float64)
    if not np.all(np.isfinite(arr)):
        raise FrameError("non_finite", f"sensor {key}: 'calibrated' holds NaN or Inf")
    return arr.reshape(n, 3)


def _sensor_taxels(obj, key: str, expected: int) -> None:
    if not isinstance(obj, dict):
        raise FrameError("bad_type", f"sensor {key}: {type(obj).__name__}, not an object")
    if "taxels" not in obj:
        raise FrameError("missing_key", f"sensor {key}: no 'taxels'")
    if not _is_int(obj["taxels"]):
        raise FrameError("bad_type", f"sensor {key}: 'taxels' is not an integer")
    if obj["taxels"] != expected:
        raise FrameError("bad_length", f"sensor {key}: {obj['taxels']} taxels, expected {expected}")


def parse_frame(message, layout: Layout, max_bytes: int = DEFAULT_MAX_BYTES) -> RawFrame | None:
    """Validate one WebSocket message (``str`` or ``bytes``); ``None`` for the welcome frame.

    Raises :class:`FrameError` (``reason`` in :data:`REJECT_REASONS`) for anything else that
    is not a complete, valid frame; never any other exception for any input.
    """
    if not isinstance(message, (str, bytes, bytearray, memoryview)):
        raise FrameError("not_text", f"{type(message).__name__} frame")
    if len(message) > max_bytes:
        raise FrameError("oversized", f"{len(message)} bytes > max_bytes {max_bytes}")
    if not isinstance(message, str):
        try:
            message = bytes(message).decode("utf-8")
        except UnicodeDecodeError:
            raise FrameError("not_text", "binary frame that is not UTF-8") from None
    try:
        obj = json.loads(message, strict=False)
    except (ValueError, RecursionError) as e:
        raise FrameError("not_json", str(e)[:80]) from None
    if not isinstance(obj, dict):
        raise FrameError("not_object", f"top level is {type(obj).__name__}")
    if "message" not in obj:
        raise FrameError("missing_key", "no 'message'")
    seq = obj["message"]
    if isinstance(seq, str) and seq.strip().lower() == "welcome":
        return None
    if not _is_int(seq):
        raise FrameError("bad_type", f"'message' is {type(seq).__name__}, not an integer")
    if "time" not in obj:
        raise FrameError("missing_key", "no 'time'")
    t = obj["time"]
    if not _is_number(t):
        raise FrameError("bad_type", f"'time' is {type(t).__name__}, not a number")
    if not math.isfinite(t):
        raise FrameError("non_finite", f"'time' is {t}")
    if seq < 0:
        raise FrameError("out_of_range", f"'message' {seq} < 0")
    sensors = {}
    for k, v in obj.items():
        try:
            sensors[str(int(k))] = (k, v)
        except (ValueError, TypeError):
            continue
    if not sensors:
        raise FrameError("missing_key", "no sensor objects (integer keys)")
    ns = obj.get("sensors")
    if ns is not None and (not _is_int(ns) or ns != len(sensors)):
        raise FrameError("sensor_count", f"'sensors' is {ns!r} but {len(sensors)} sensor objects")
    for key, sobj in sensors.values():
        if not isinstance(sobj, dict):
            raise FrameError("bad_type", f"sensor {key}: {type(sobj).__name__}, not an object")
    T = layout.num_taxels
    only = next(iter(sensors.values()))[1] if len(sensors) == 1 else None
    if only is not None and (only.get("taxels") == T or only.get("model") in WHOLE_HAND_MODELS.values()):
        key = next(iter(sensors.values()))[0]
        _sensor_taxels(only, key, T)
        counts = _counts(only, key, T)[layout.stream_perm]
        cal = _calibrated(only, key, T)
        return RawFrame(seq, float(t), counts, np.ones(T, dtype=bool),
                        None if cal is None else cal[layout.stream_perm], "whole")
    counts = np.zeros((T, 3), dtype=np.uint16)
    valid = np.zeros(T, dtype=bool)
    cal_all, any_cal = np.zeros((T, 3)), False
    unknown = [k for k in sensors if k not in layout.sensor_keys]
    if unknown:
        raise FrameError("unknown_sensor", f"sensor keys {unknown[:4]} not in the layout's sensor_keys")
    missing = [k for k in layout.sensor_keys if k not in sensors]
    if missing:
        raise FrameError("missing_sensor", f"sensors {missing[:4]} missing from the frame")
    for skey, (key, sobj) in sensors.items():
        name = layout.sensor_keys[skey]
        sl = layout.slice(name)
        n = sl.stop - sl.start
        _sensor_taxels(sobj, key, n)
        counts[sl] = _counts(sobj, key, n)
        valid[sl] = True
        cal = _calibrated(sobj, key, n)
        if cal is not None:
            cal_all[sl], any_cal = cal, True
    return RawFrame(seq, float(t), counts, valid, cal_all if any_cal else None, "module")


# --- encoding (the server side) ----------------------------------------------------------
def welcome_frame() -> str:
    """The first frame a server sends a new client; it carries no data."""
    return json.dumps({"message": "Welcome", "time": 0.0, "sensors": 0})


def _hex(values: np.ndarray, newline_every: int) -> str:
    toks = [f"{int(v):04X}" for v in values]
    if newline_every > 0:
        return ",\n".join(",".join(toks[i:i + newline_every]) for i in range(0, len(toks), newline_every))
    return ",".join(toks)


def _check_counts(counts, layout: Layout) -> np.ndarray:
    c = np.asarray(counts)
    if c.shape != (layout.num_taxels, 3) or c.dtype != np.uint16:
        raise ValueError(f"counts: expected uint16 ({layout.num_taxels}, 3) in module order, "
                         f"got {c.dtype} {c.shape}")
    return c


def encode_whole(seq: int, t: float, counts, layout: Layout, calibrated=None,
                 handedness: str = "right", newline_every: int = 48, temp_k: float = 300.0) -> str:
    """A whole-hand frame like the real server's: ``integer``, ``data`` (hex with raw newlines
    every ``newline_every`` values, so not strict JSON), ``temp``, ``ups``, ``type``,
    ``version``, ``sendtime``. ``counts`` and ``calibrated`` are ``(T, 3)`` in module order."""
    c = _check_counts(counts, layout)
    inv = np.empty_like(layout.stream_perm)
    inv[layout.stream_perm] = np.arange(len(inv))
    stream = c[inv].reshape(-1)  # stream position s holds module row stream_perm[s]
    T = layout.num_taxels
    cal = None if calibrated is None else np.asarray(calibrated, dtype=np.float64)[inv].reshape(-1).tolist()
    placeholder = "@@DATA@@"
    body = {"message": int(seq), "time": float(t), "type": "data", "version": 2,
            "sendtime": float(t), "sensors": 1,
            "1": {"data": placeholder, "integer": stream.tolist(), "sensor": "1", "taxels": T,
                  "model": WHOLE_HAND_MODELS.get(handedness, "XR23AHRCPP"), "calibrated": cal,
                  "temp": [temp_k] * T, "handedness": handedness, "ups": [0] * 18}}
    text = json.dumps(body)
    return text.replace(placeholder, _hex(stream, newline_every), 1)


def encode_modules(seq: int, t: float, counts, layout: Layout, calibrated=None) -> str:
    """A per-module frame: one sensor object per layout sensor key, ``data`` as hex."""
    c = _check_counts(counts, layout)
    body: dict = {"message": int(seq), "time": float(t), "sensors": len(layout.sensor_keys)}
    for key, name in layout.sensor_keys.items():
        sl = layout.slice(name)
        m = layout.names.index(name)
        cal = None if calibrated is None else np.asarray(calibrated, dtype=np.float64)[sl].reshape(-1).tolist()
        body[key] = {"data": _hex(c[sl].reshape(-1), 0), "sensor": key, "taxels": sl.stop - sl.start,
                     "model": layout.models[m], "calibrated": cal}
    return json.dumps(body)
