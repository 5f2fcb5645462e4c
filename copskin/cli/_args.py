"""Argument helpers shared by the verbs of :mod:`copskin.cli`."""

from __future__ import annotations

from copskin.errors import UsageError, user_input

__all__ = ["key_values"]


def key_values(items, flag: str) -> dict:
    """``["KEY=VALUE", ...]`` of a repeatable ``flag`` as ``{KEY: value}``, each value read as YAML
    (``--set eval_cap_s=40`` -> ``{"eval_cap_s": 40}``); a malformed item is the user's error
    naming ``flag``."""
    import yaml

    out = {}
    for kv in items:
        if "=" not in kv or not kv.split("=", 1)[0].strip():
            raise UsageError(f"{flag} {kv!r}: expected KEY=VALUE")
        k, v = kv.split("=", 1)
        with user_input(f"{flag} {kv!r}", (yaml.YAMLError,)):
            out[k.strip()] = yaml.safe_load(v)
    return out
