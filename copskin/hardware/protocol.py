"""The XELA server protocol (hardware.md §3): parse and validate frames, and encode them.

No network here: :func:`parse_frame` turns one WebSocket text frame into a :class:`RawFrame`
or raises :class:`FrameError` with a machine-readable ``reason``; the ``encode_*`` functions
write frames the way the server does (the emulator uses them).

Two formats, detected per frame:

* **per-module** — ``{"message": seq, "time": t, "sensors": S, "<key>": {"data": "7ED9,...",
  "taxels": N, "model": ..., "calibrated": null | [3N floats]}, ...}``; sensor keys map to
  modules by id (:attr:`Layout.sensor_keys`, ``"13"`` → ``index_tip``) when they all are module
  ids, else by position (:attr:`Layout.position_keys`, ``"1"``, ``"2"``, … as real per-module
  servers number them; see :mod:`.layout`);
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
``calibrated`` list, when not null, of ``3 × taxels`` finite numbers within
±:data:`MAX_CALIBRATED_N`. Plausibility: with both ``integer`` and ``data`` present they must
hold the same counts (``inconsistent``); a whole-hand model name (``XR23AHLCPP`` left,
``XR23AHRCPP`` right) or ``handedness`` must match ``Layout.hand`` (``wrong_hand``) and each
other (``inconsistent``); ``temp`` outside :data:`TEMP_RANGE_K` is dropped, not trusted.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass

import numpy as np

from .layout import Layout

__all__ = ["REJECT_REASONS", "FrameError", "Layout", "RawFrame", "parse_frame", "welcome_frame",
           "encode_whole", "encode_modules", "WHOLE_HAND_MODELS", "DEFAULT_MAX_BYTES", "MAX_CALIBRATED_N",
           "TEMP_RANGE_K", "hand_of_model"]

WHOLE_HAND_MODELS = {"right": "XR23AHRCPP", "left": "XR23AHLCPP"}
DEFAULT_MAX_BYTES = 1 << 20  # a whole-hand frame with every optional field is ~40 kB
#: largest plausible |calibrated| value per taxel axis (N); the vendor's limit is 3 N normal per taxel
MAX_CALIBRATED_N = 100.0
#: plausible per-taxel temperatures (K); outside it the frame's ``temp`` is dropped (``temp`` None)
TEMP_RANGE_K = (200.0, 400.0)

#: every reason a frame can be rejected for, in the order the checks run (``no_calibrated``
#: is raised by the decoder when the server's calibration is required but absent)
REJECT_REASONS = ("oversized", "not_text", "not_json", "not_object", "missing_key", "bad_type",
                  "non_finite", "out_of_range", "unknown_sensor", "missing_sensor", "sensor_count",
                  "bad_hex", "bad_length", "wrong_hand", "inconsistent", "no_calibrated")

_HEX_TOKEN = re.compile(r"[0-9A-Fa-f]{1,4}")
_SEP = re.compile(r"[\s,]+")


class FrameError(ValueError):
    """A rejected frame; ``reason`` is one of :data:`REJECT_REASONS`."""

    def __init__(self, reason: str, detail: str):
        assert reason in REJECT_REASONS, reason
        super().__init__(f"{reason}: {detail}")
        self.reason = reason
        self.detail = detail


def hand_of_model(model) -> str | None:
    """``"right"`` / ``"left"`` for a whole-hand model name (``XR23AHRCPP`` / ``XR23AHLCPP``), else None."""
    for hand, m in WHOLE_HAND_MODELS.items():
        if model == m:
            return hand
    return None


@dataclass(frozen=True, eq=False)
class RawFrame:
    """One validated frame: ``seq``, server ``time`` (Unix s), ``counts (T, 3)`` uint16 and
    ``valid (T,)`` bool (taxels present in this frame) in module order, ``calibrated (T, 3)``
    float64 newtons in taxel frames (the server's convention) or ``None``, ``format``
    (``"whole"`` | ``"module"``), ``keys`` (``"whole"``, ``"id"`` or ``"position"``: how the
    sensor objects were mapped), ``temp (T,)`` float64 kelvin or ``None`` (absent or
    implausible), ``models`` the sensor objects' model names, ``hand`` detected from a
    whole-hand model name (or ``None``), ``both_encodings`` whether ``integer`` and ``data``
    were both present (and agreed)."""

    seq: int
    time: float
    counts: np.ndarray
    valid: np.ndarray
    calibrated: np.ndarray | None
    format: str
    keys: str = "whole"
    temp: np.ndarray | None = None
    models: tuple = ()
    hand: str | None = None
    both_encodings: bool = False


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _integer_counts(vals, key: str) -> np.ndarray:
    if not isinstance(vals, list):
        raise FrameError("bad_type", f"sensor {key}: 'integer' is {type(vals).__name__}, not a list")
    try:
        arr = np.array(vals) if vals else np.zeros(0, dtype=np.int64)
    except (ValueError, TypeError, OverflowError):
        raise FrameError("bad_type", f"sensor {key}: 'integer' is not a flat list of integers") from None
    if arr.ndim != 1 or arr.dtype.kind not in "iu":
        raise FrameError("bad_type", f"sensor {key}: 'integer' holds non-integers")
    return arr


def _hex_counts(data, key: str) -> np.ndarray:
    if not isinstance(data, str):
        raise FrameError("bad_type", f"sensor {key}: 'data' is {type(data).__name__}, not a string")
    # fast path: every token exactly 4 hex digits ("7ED9,7F39,..."), as servers send them
    compact = data.strip().replace(",\n", ",").replace(", ", ",")
    if len(compact) % 5 == 4 and compact[4::5] == "," * (len(compact) // 5):
        try:
            return np.frombuffer(bytes.fromhex(compact.replace(",", "")), dtype=">u2").astype(np.int64)
        except ValueError:
            pass  # not hex: the general path names the bad token
    tokens = [t for t in _SEP.split(data) if t]
    bad = next((t for t in tokens if not _HEX_TOKEN.fullmatch(t)), None)
    if bad is not None:
        raise FrameError("bad_hex", f"sensor {key}: {bad[:16]!r} is not 1-4 hex digits")
    return np.array([int(t, 16) for t in tokens], dtype=np.int64)


def _checked(arr: np.ndarray, key: str, n: int, what: str) -> np.ndarray:
    if arr.shape[0] != 3 * n:
        raise FrameError("bad_length", f"sensor {key}: {arr.shape[0]} values in '{what}', expected 3 x {n} taxels")
    if arr.size and (arr.min() < 0 or arr.max() > 0xFFFF):
        raise FrameError("out_of_range", f"sensor {key}: counts outside [0, 65535] in '{what}'")
    return arr


def _counts(obj: dict, key: str, n: int) -> tuple[np.ndarray, bool]:
    """``(n, 3)`` uint16 counts of one sensor object, and whether both encodings were present.
    With both ``integer`` and ``data``, they must hold the same counts (``inconsistent``)."""
    has_int = obj.get("integer") is not None
    if has_int:
        arr = _checked(_integer_counts(obj["integer"], key), key, n, "integer")
    elif "data" in obj:
        arr = _checked(_hex_counts(obj["data"], key), key, n, "data")
    else:
        raise FrameError("missing_key", f"sensor {key}: neither 'integer' nor 'data'")
    both = has_int and isinstance(obj.get("data"), str)
    if both:
        other = _checked(_hex_counts(obj["data"], key), key, n, "data")
        if not np.array_equal(arr, other):
            k = int(np.flatnonzero(arr != other)[0])
            raise FrameError("inconsistent", f"sensor {key}: 'integer' and 'data' differ at value {k} "
                                             f"({int(arr[k])} vs {int(other[k])})")
    return arr.astype(np.uint16).reshape(n, 3), both


def _calibrated(obj: dict, key: str, n: int) -> np.ndarray | None:
    cal = obj.get("calibrated")
    if cal is None:
        return None
    if not isinstance(cal, list) or not all(_is_number(v) for v in cal):
        raise FrameError("bad_type", f"sensor {key}: 'calibrated' is not null or a list of numbers")
    if len(cal) != 3 * n:
        raise FrameError("bad_length", f"sensor {key}: 'calibrated' has {len(cal)} values, expected {3 * n}")
    try:
        arr = np.asarray(cal, dtype=np.float64)
    except OverflowError:
        raise FrameError("out_of_range", f"sensor {key}: 'calibrated' value beyond float64") from None
    if not np.all(np.isfinite(arr)):
        raise FrameError("non_finite", f"sensor {key}: 'calibrated' holds NaN or Inf")
    big = np.abs(arr).max() if arr.size else 0.0
    if big > MAX_CALIBRATED_N:
        raise FrameError("out_of_range", f"sensor {key}: 'calibrated' holds {big:.3g} N, beyond the plausible "
                                         f"{MAX_CALIBRATED_N:g} N per taxel axis")
    return arr.reshape(n, 3)


def _temp(obj: dict, n: int) -> np.ndarray | None:
    """Per-taxel temperatures (K) of a sensor object, or None when absent or implausible."""
    t = obj.get("temp")
    if not isinstance(t, list) or len(t) != n:
        return None
    try:
        arr = np.array(t)
    except (ValueError, TypeError, OverflowError):
        return None
    if arr.ndim != 1 or arr.dtype.kind not in "iuf":  # numbers only (a bool reads 0/1: out of range)
        return None
    arr = arr.astype(np.float64)
    lo, hi = TEMP_RANGE_K
    if not (np.all(np.isfinite(arr)) and arr.min() >= lo and arr.max() <= hi):
        return None
    return arr


def _sensor_taxels(obj, key: str, expected: int, where: str = "") -> None:
    if not isinstance(obj, dict):
        raise FrameError("bad_type", f"sensor {key}: {type(obj).__name__}, not an object")
    if "taxels" not in obj:
        raise FrameError("missing_key", f"sensor {key}: no 'taxels'")
    if not _is_int(obj["taxels"]):
        raise FrameError("bad_type", f"sensor {key}: 'taxels' is not an integer")
    if obj["taxels"] != expected:
        raise FrameError("bad_length", f"sensor {key}: {obj['taxels']} taxels, expected {expected}{where}")


def _whole(only: dict, key: str, t: float, seq: int, layout: Layout) -> RawFrame:
    T = layout.num_taxels
    model = only.get("model")
    hand = hand_of_model(model)
    stated = only.get("handedness")
    if isinstance(stated, str) and hand is not None and stated.strip().lower() != hand:
        raise FrameError("inconsistent", f"sensor {key}: model {model} is a {hand} hand but handedness is {stated!r}")
    if hand is None and isinstance(stated, str) and stated.strip().lower() in ("right", "left"):
        hand = stated.strip().lower()
    if hand is not None and hand != layout.hand:
        raise FrameError("wrong_hand", f"sensor {key}: a {hand} hand ({model}) but the layout is the "
                                       f"{layout.hand} hand's; copskin has only the right-hand geometry")
    _sensor_taxels(only, key, T)
    counts, both = _counts(only, key, T)
    cal = _calibrated(only, key, T)
    temp = _temp(only, T)
    p = layout.stream_perm
    return RawFrame(seq, float(t), counts[p], np.ones(T, dtype=bool), None if cal is None else cal[p], "whole",
                    "whole", None if temp is None else temp[p], (str(model),), hand, both)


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
        except (ValueError, TypeError, OverflowError):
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
    if only is not None and (only.get("taxels") == T or hand_of_model(only.get("model")) is not None):
        return _whole(only, next(iter(sensors.values()))[0], t, seq, layout)
    keys = set(sensors)
    if keys <= set(layout.sensor_keys):
        mapping, mode = layout.sensor_keys, "id"
    elif layout.position_keys is not None and keys <= set(layout.position_keys):
        mapping, mode = layout.position_keys, "position"
    else:
        unknown = sorted(keys - set(layout.sensor_keys), key=lambda k: int(k))
        pos = "" if layout.position_keys is None else f" nor positions 1..{len(layout.position_keys)}"
        raise FrameError("unknown_sensor", f"sensor keys {unknown[:4]} are neither module ids of the layout{pos}")
    missing = [k for k in mapping if k not in sensors]
    if missing:
        hint = "" if mode == "id" else "; a server with other or fewer modules needs server.sensor_keys"
        raise FrameError("missing_sensor", f"sensors {missing[:4]} missing from the frame (keys read by {mode}){hint}")
    counts = np.zeros((T, 3), dtype=np.uint16)
    valid = np.zeros(T, dtype=bool)
    cal_all, all_cal = np.zeros((T, 3)), True
    temp_all, all_temp = np.zeros(T), True
    models, both_all = [], True
    for skey, (key, sobj) in sensors.items():
        name = mapping[skey]
        sl = layout.slice(name)
        n = sl.stop - sl.start
        where = "" if mode == "id" else (f" (position {skey} read as {name}; a server with another order needs "
                                         "server.sensor_keys in the calibration file)")
        _sensor_taxels(sobj, key, n, where)
        counts[sl], both = _counts(sobj, key, n)
        both_all &= both
        valid[sl] = True
        cal = _calibrated(sobj, key, n)
        if cal is None:
            all_cal = False
        else:
            cal_all[sl] = cal
        tm = _temp(sobj, n)
        if tm is None:
            all_temp = False
        else:
            temp_all[sl] = tm
        models.append(str(sobj.get("model")))
    return RawFrame(seq, float(t), counts, valid, cal_all if all_cal else None, "module", mode,
                    temp_all if all_temp else None, tuple(models), None, both_all)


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


def _temps(temp_k, inv, T: int) -> list:
    """``temp_k`` (a scalar or ``(T,)`` in module order) as the stream-ordered list of a frame."""
    t = np.asarray(temp_k, dtype=np.float64)
    if t.ndim == 0:
        return [float(t)] * T
    if t.shape != (T,) or not np.all(np.isfinite(t)):
        raise ValueError(f"temp_k: expected a temperature or ({T},) finite kelvin, got shape {t.shape}")
    return t[inv].tolist()


def encode_whole(seq: int, t: float, counts, layout: Layout, calibrated=None,
                 handedness: str = "right", newline_every: int = 48, temp_k: float = 300.0) -> str:
    """A whole-hand frame like the real server's: ``integer``, ``data`` (hex with raw newlines
    every ``newline_every`` values, so not strict JSON), ``temp``, ``ups``, ``type``,
    ``version``, ``sendtime``. ``counts`` and ``calibrated`` are ``(T, 3)`` in module order;
    ``temp_k`` one temperature (K) for every taxel or ``(T,)`` in module order."""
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
                  "temp": _temps(temp_k, inv, T), "handedness": handedness, "ups": [0] * 18}}
    text = json.dumps(body)
    return text.replace(placeholder, _hex(stream, newline_every), 1)


def encode_modules(seq: int, t: float, counts, layout: Layout, calibrated=None, keys: str = "id") -> str:
    """A per-module frame: one sensor object per module, ``data`` as hex; ``keys="id"`` keys
    them by :attr:`Layout.sensor_keys` (copskin's emulator), ``"position"`` by
    :attr:`Layout.position_keys` (``"1"``, ``"2"``, … as real per-module servers do)."""
    c = _check_counts(counts, layout)
    if keys == "id":
        mapping = layout.sensor_keys
    elif keys == "position":
        if layout.position_keys is None:
            raise ValueError("keys: 'position' needs a layout with position_keys (not explicit sensor_keys)")
        mapping = layout.position_keys
    else:
        raise ValueError(f"keys: expected 'id' or 'position', got {keys!r}")
    body: dict = {"message": int(seq), "time": float(t), "sensors": len(mapping)}
    for key, name in mapping.items():
        sl = layout.slice(name)
        m = layout.names.index(name)
        cal = None if calibrated is None else np.asarray(calibrated, dtype=np.float64)[sl].reshape(-1).tolist()
        body[key] = {"data": _hex(c[sl].reshape(-1), 0), "sensor": key, "taxels": sl.stop - sl.start,
                     "model": layout.models[m], "calibrated": cal}
    return json.dumps(body)
