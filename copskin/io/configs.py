"""Dataclass configs as plain data (YAML-ready) and the one dotted-key override mechanism.

``plain(x)`` turns dataclasses, dicts, sequences and numpy values into YAML-safe data (every
file copskin writes as YAML goes through it); ``config_to_dict(cfg)`` is it for a config; ``config_from_dict(cls, d)`` is its inverse (unknown keys raise); ``set_dotted(cfg,
"a.b.c", value)`` sets one nested field, casting ``value`` to the field's current type. Every
command line ``--set`` / ``--rl`` and :func:`copskin.tasks.make` override goes through
``set_dotted``.
"""

from __future__ import annotations

import dataclasses
import typing

__all__ = ["plain", "config_to_dict", "config_from_dict", "set_dotted"]


def plain(v):
    """``v`` as YAML-safe plain data: dataclasses → dicts of their fields, dicts → dicts with
    ``str`` keys, tuples / lists / numpy arrays → (nested) lists, numpy scalars → Python ``float``
    / ``int`` / ``bool``; anything else as it is."""
    if dataclasses.is_dataclass(v) and not isinstance(v, type):
        return {f.name: plain(getattr(v, f.name)) for f in dataclasses.fields(v)}
    if isinstance(v, dict):
        return {str(k): plain(x) for k, x in v.items()}
    if isinstance(v, (tuple, list)):
        return [plain(x) for x in v]
    try:
        import numpy as np
    except ImportError:  # pragma: no cover
        return v
    if isinstance(v, np.ndarray):
        return plain(v.tolist())
    if isinstance(v, np.bool_):
        return bool(v)
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, np.floating):
        return float(v)
    return v


def config_to_dict(cfg) -> dict:
    """A dataclass config as plain data (:func:`plain`: tuples become lists)."""
    return plain(cfg)


def config_from_dict(cls, d: dict):
    """Inverse of :func:`config_to_dict` for dataclass ``cls``; unknown keys raise."""
    hints = typing.get_type_hints(cls)
    known = {f.name: f for f in dataclasses.fields(cls)}
    bad = set(d) - set(known)
    if bad:
        raise ValueError(f"{cls.__name__}: unknown field(s) {sorted(bad)}")
    kw = {}
    for k, v in d.items():
        t = hints.get(k)
        if isinstance(t, type) and dataclasses.is_dataclass(t) and isinstance(v, dict):
            kw[k] = config_from_dict(t, v)
        elif isinstance(v, list) and isinstance(getattr(cls, k, None) if k in cls.__dict__ else None, tuple):
            kw[k] = tuple(v)
        elif isinstance(v, list) and typing.get_origin(t) is tuple:
            kw[k] = tuple(v)
        else:
            kw[k] = v
    return cls(**kw)


def set_dotted(cfg, key: str, value):
    """Set ``cfg.<a>.<b>... = value`` for a dotted ``key`` (e.g. ``"ppo.learning_rate"``,
    ``"rewards.goal_distance.weight"``) of a nested dataclass config; ``value`` is cast to the
    current value's type (a list for a tuple field; a dict for a dataclass field sets each of
    its keys in turn). Unknown keys raise ``ValueError`` listing the valid ones."""
    obj, parts = cfg, key.split(".")
    for i, part in enumerate(parts):
        names = [f.name for f in dataclasses.fields(obj)] if dataclasses.is_dataclass(obj) else []
        if part not in names:
            where = ".".join(parts[:i]) or type(cfg).__name__
            raise ValueError(f"config key {key!r}: {where} has no field {part!r}; expected one of {names}")
        if i < len(parts) - 1:
            obj = getattr(obj, part)
    old = getattr(obj, parts[-1])
    if dataclasses.is_dataclass(old) and isinstance(value, dict):
        for k, v in value.items():
            set_dotted(cfg, f"{key}.{k}", v)
        return
    if isinstance(old, (int, float)) and not isinstance(old, bool) and isinstance(value, str):
        try:  # YAML 1.1 reads "3e-4" (no dot) as a string
            value = float(value)
        except ValueError:
            pass
    if isinstance(old, tuple):
        value = tuple(value) if isinstance(value, (list, tuple)) else (value,)
    elif isinstance(old, bool) or old is None or isinstance(value, type(old)):
        pass
    elif isinstance(old, (int, float)) and isinstance(value, (int, float)):
        value = type(old)(value)
    else:
        raise ValueError(f"config key {key!r}: expected a {type(old).__name__}, got {value!r}")
    setattr(obj, parts[-1], value)
