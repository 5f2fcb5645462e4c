"""Where each module's taxels sit in module order, and how a XELA server names the modules.

Module order: the 18 modules of :data:`copskin.tactile.xela.MODULES` concatenated, taxel ``k``
of module ``m`` at row ``offsets[m] + k`` (368 rows for the whole hand).

How a per-module server keys its sensor objects differs between servers (hardware.md, "what
real servers do"):

* **by module id** — ``"13"`` → ``index_tip``, ``"1"`` → ``thumb_middle`` (the XELA id as an
  integer; what copskin's emulator sends by default): :attr:`Layout.sensor_keys`;
* **by position** — real per-module servers number their sensors ``"1"``, ``"2"``, … in server
  order: :attr:`Layout.position_keys` maps position → module. The default order is the order
  in which the modules first appear in the whole-hand stream (``reference/xela/
  whole_hand_stream_order.csv``: thumb tip, thumb distal, thumb middle, index tip, …); it is
  an assumption to verify at bring-up (``copskin hw check`` prints position → module, taxel
  count and model; a count that does not match is rejected with the position named). Another
  wiring is given explicitly as ``sensor_keys`` (``server.sensor_keys`` of the calibration
  file); explicit keys turn the positional fallback off.

A frame whose keys are all module ids is read by id; otherwise, when its keys are all
positions, by position (:func:`copskin.hardware.protocol.parse_frame` decides per frame,
and says which in ``RawFrame.keys``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..tactile import xela

__all__ = ["Layout", "default_position_order", "HANDS"]

HANDS = ("right", "left")


def default_position_order() -> tuple[str, ...]:
    """Module names in order of first appearance in the whole-hand stream (the default
    positional order of a per-module server)."""
    seen: list[str] = []
    for name, _ in xela.stream_order():
        if name not in seen:
            seen.append(name)
    return tuple(seen)


@dataclass(frozen=True, eq=False)
class Layout:
    """Where each module's taxels sit in module order, and how the server names them.

    ``names``, ``module_ids``, ``models``, ``counts`` per module; ``offsets[m]`` the first row
    of module ``m``; ``stream_perm (T,)`` int64: module-order row ``r`` is stream position
    ``stream_perm[r]`` (built from :func:`copskin.tactile.xela.stream_indices`);
    ``sensor_keys``: per-module-format key → module name (by id, or an explicit wiring);
    ``position_keys``: positional key (``"1"``…) → module name, or ``None`` (no fallback);
    ``hand``: ``"right"`` (the only geometry copskin has).
    """

    names: tuple[str, ...]
    module_ids: tuple[str, ...]
    models: tuple[str, ...]
    counts: tuple[int, ...]
    offsets: tuple[int, ...]
    stream_perm: np.ndarray
    sensor_keys: dict
    position_keys: dict | None = None
    hand: str = "right"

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

    def count(self, name: str) -> int:
        """Taxels of module ``name``."""
        sl = self.slice(name)
        return sl.stop - sl.start

    def split(self, x) -> dict:
        """Module-order rows ``(..., T, k)`` → name → ``(..., N_m, k)`` views."""
        return {n: x[..., self.slice(n), :] for n in self.names}

    @property
    def explicit_keys(self) -> bool:
        """True when ``sensor_keys`` was given (no positional fallback)."""
        return self.position_keys is None

    @classmethod
    def allegro_right(cls, sensor_keys: dict | None = None, position_order=None) -> "Layout":
        """The 18 modules of the right Allegro hand (:data:`copskin.tactile.xela.MODULES`).

        ``sensor_keys`` (key → module name) overrides the default by-id keys and turns the
        positional fallback off; ``position_order`` (module names, position 1 first) overrides
        :func:`default_position_order`."""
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
        if sensor_keys is None:
            keys = {str(int(i)): n for n, i in zip(names, ids)}
            order = default_position_order() if position_order is None else tuple(position_order)
            bad = [n for n in order if n not in names]
            if bad or len(set(order)) != len(order):
                raise ValueError(f"position_order: expected distinct module names from {names}, got {list(order)}")
            pos = {str(k + 1): n for k, n in enumerate(order)}
        else:
            if not isinstance(sensor_keys, dict) or not sensor_keys:
                raise ValueError("sensor_keys: expected a non-empty mapping key -> module name")
            keys, pos = {}, None
            for k, n in sensor_keys.items():
                try:
                    keys[str(int(k))] = n
                except (TypeError, ValueError):
                    raise ValueError(f"sensor_keys: key {k!r} is not an integer") from None
            if len(set(keys.values())) != len(keys):
                raise ValueError("sensor_keys: a module appears under two keys")
        unknown = [n for n in keys.values() if n not in names]
        if unknown:
            raise ValueError(f"sensor_keys: unknown module names {unknown}")
        return cls(names, ids, tuple(a.model for a in arrays.values()), counts, offsets, perm, keys, pos)
