"""Argument helpers shared by the verbs of :mod:`copskin.cli`."""

from __future__ import annotations

from copskin.errors import UsageError, user_input

__all__ = ["key_values", "add_cop_estimator"]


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


def add_cop_estimator(p, context: str = "") -> None:
    """``--cop-method`` / ``--cop-normal``: the deploy observation's taxels → CoP estimator and
    projection normal (``None`` by default: :func:`copskin.hardware.policy.deploy_estimator`);
    ``context`` prefixes the help (e.g. ``"with --world emulator: "``)."""
    p.add_argument("--cop-method", choices=("paper", "refined"), default=None,
                   help=context + "taxels -> CoP estimator of the observation: refined (it recovers the contact the "
                        "simulator reports, docs/world.md) or paper (the paper's weighted mean); default: the "
                        "policy's own when it trained through the taxels (round trip / mask), else refined")
    p.add_argument("--cop-normal", choices=("estimate", "surface"), default=None,
                   help=context + "normal of the normal-only CoP force: the sensing surface's at the estimated point, "
                        "as the simulator projects, or the estimator's n_cop (the paper's); default as --cop-method "
                        "(else surface)")
