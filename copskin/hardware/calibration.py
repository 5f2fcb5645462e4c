"""Counts → newtons for XELA taxels, and the taxel rotations, from a calibration file.

For taxel ``i`` (module order, see :class:`~copskin.hardware.protocol.Layout`) and axis ``a``
of its own taxel frame ``T_i``:

    f_T[i, a] = sign[i, a] · (counts[i, a] − offset[i, a]) / gain[i, a]        (N)
    f_S[i]    = R_i f_T[i]                                                      (sensor frame)

with ``offset`` in counts (the reading at rest; replaced by a tare), ``gain > 0`` in counts per
newton, ``sign ∈ {−1, +1}`` and ``R_i`` the calibrated taxel → sensor rotation
(:func:`copskin.tactile.cop.taxel_to_sensor`). The inverse (used by the emulator's response
model) is ``counts = offset + sign · gain · (R_iᵀ f_S)``.

Masked taxels (optional, ``masked (T,)`` bool: dead or stuck ones found at bring-up) are
read as absent: zero force and ``valid = False``, whatever they report.

Temperature (optional): with per-taxel coefficients ``temp_coeff[i, a]`` (counts per kelvin,
default 0) and a reference ``temp_ref[i]`` (K: the temperature at the tare, else the file's),
the counts are first corrected to ``counts − temp_coeff · (temp − temp_ref)``.

Server calibration (optional, off by default): a server with its calibration on sends
``calibrated`` newtons in *its* sign convention, which is not the library's (on the vendor's
default config a fingertip press reads + from counts but −13 N from ``calibrated``). With
``use_server = True`` the decoder uses ``f_T = server_sign · calibrated`` for every frame and
rejects frames without it; otherwise it always uses the counts. Never both in one stream.
``copskin hw check`` measures ``server_sign`` from a press.

**Nominal values — not measurements.** The vendor publishes no sensitivity and no sign per
axis (hardware.md §2). The defaults are: offset 32768 (idle counts), gain 700 counts/N on all
three axes (the vendor's simulated server maps ≈10085 counts to 14 N on z; x and y are
unknown and simply set equal), sign ``(+1, +1, −1)`` — counts rise under normal pressure
while the library's taxel ``z`` axis is the *outward* normal and forces are those acting on
the link, so a press is ``f_T,z < 0`` — and the nominal rotations of the module geometry.
Measure gains and signs at bring-up (tare at rest, then known loads or the torque-based
orientation calibration) and put them in the file.

YAML file (``format: copskin.xela_calibration/1``)::

    format: copskin.xela_calibration/1
    nominal: false            # true while any value is the nominal default
    defaults: {offset: 32768, gain: [700, 700, 700], sign: [1, 1, -1]}
    server:                   # optional
      sensor_keys: {"1": thumb_tip, ...}   # a per-module server's key -> module (its wiring)
      use_calibrated: false   # use the server's calibrated newtons instead of the counts
      calibrated_sign: [1, 1, -1]          # library = sign * server, per axis
    temperature: {ref_k: 301.2}            # optional: scalar or one value per taxel (module order)
    modules:
      index_tip:
        temp_coeff: 0.0            # optional, counts per kelvin, same broadcasting as offset
        masked: [3, 17]            # optional: taxels (0-based) that are dead or stuck; read as absent
        offset: [[x, y, z], ...]   # scalar, [x, y, z], or one triple per taxel
        gain: [650, 660, 712]      # same broadcasting; counts per newton, > 0
        sign: [1, -1, -1]          # same broadcasting; each ±1
        rotations: [[[...]]]       # optional (N, 3, 3) taxel→sensor; default nominal

Modules not listed take the defaults. Files are written atomically (temp file + rename).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, replace

import numpy as np
import torch
import yaml

from ..tactile.cop import sensor_to_taxel, taxel_to_sensor
from ..io.files import atomic_write_text
from ..tactile import xela
from .protocol import Layout

__all__ = ["XelaCalibration", "NOMINAL_OFFSET", "NOMINAL_GAIN", "NOMINAL_SIGN", "FORMAT"]

FORMAT = "copskin.xela_calibration/1"
NOMINAL_OFFSET = 32768.0
NOMINAL_GAIN = (700.0, 700.0, 700.0)  # counts per newton; z from the vendor's simulated server
NOMINAL_SIGN = (1.0, 1.0, -1.0)


def _broadcast(value, n: int, what: str) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 0 or arr.shape == (3,) or arr.shape == (n, 3):
        out = np.broadcast_to(arr, (n, 3)).copy()
    else:
        raise ValueError(f"{what}: expected a scalar, [x, y, z] or ({n}, 3), got shape {arr.shape}")
    if not np.all(np.isfinite(out)):
        raise ValueError(f"{what}: contains NaN or Inf")
    return out


def _check_rotations(r: np.ndarray, what: str) -> np.ndarray:
    if r.ndim != 3 or r.shape[1:] != (3, 3) or not np.all(np.isfinite(r)):
        raise ValueError(f"{what}: expected finite (N, 3, 3) rotations, got shape {r.shape}")
    err = np.abs(np.einsum("nji,njk->nik", r, r) - np.eye(3)).max() if len(r) else 0.0
    if err > 1e-6 or (len(r) and np.abs(np.linalg.det(r) - 1).max() > 1e-6):
        raise ValueError(f"{what}: not proper rotations (orthonormality error {err:.2e})")
    return r


@dataclass(frozen=True, eq=False)
class XelaCalibration:
    """Per-taxel ``offset``, ``gain``, ``sign`` ``(T, 3)`` and ``rotations (T, 3, 3)`` in
    module order of ``layout``; ``nominal`` is True while any value is a nominal default."""

    layout: Layout
    offset: np.ndarray
    gain: np.ndarray
    sign: np.ndarray
    rotations: np.ndarray
    nominal: bool = True
    temp_coeff: np.ndarray | None = None
    temp_ref: np.ndarray | None = None
    use_server: bool = False
    server_sign: np.ndarray | None = None
    masked: np.ndarray | None = None

    def __post_init__(self):
        T = self.layout.num_taxels
        mask = np.zeros(T, dtype=bool) if self.masked is None else np.asarray(self.masked)
        if mask.shape != (T,) or mask.dtype != bool:
            raise ValueError(f"masked: expected a bool array of shape ({T},), got {mask.dtype} {mask.shape}")
        object.__setattr__(self, "masked", mask.copy())
        if self.temp_coeff is None:
            object.__setattr__(self, "temp_coeff", np.zeros((T, 3)))
        object.__setattr__(self, "temp_coeff", _broadcast(self.temp_coeff, T, "temp_coeff"))
        if self.temp_ref is not None:
            ref = np.broadcast_to(np.asarray(self.temp_ref, dtype=np.float64), (T,)).copy()
            if not np.all(np.isfinite(ref) & (ref > 0)):
                raise ValueError("temp_ref: expected positive finite kelvin")
            object.__setattr__(self, "temp_ref", ref)
        sign = np.ones(3) if self.server_sign is None else np.asarray(self.server_sign, dtype=np.float64)
        if sign.shape != (3,) or not np.all(np.abs(sign) == 1):
            raise ValueError(f"server_sign: expected [sx, sy, sz] with each +1 or -1, got {self.server_sign!r}")
        object.__setattr__(self, "server_sign", sign)
        for what in ("offset", "gain", "sign"):
            a = getattr(self, what)
            if not isinstance(a, np.ndarray) or a.shape != (T, 3) or not np.all(np.isfinite(a)):
                raise ValueError(f"{what}: expected a finite ({T}, 3) array")
        if not np.all(self.gain > 0):
            raise ValueError("gain: expected counts per newton > 0 on every taxel axis")
        if not np.all(np.abs(self.sign) == 1):
            raise ValueError("sign: expected each entry to be +1 or -1")
        if self.rotations.shape != (T, 3, 3):
            raise ValueError(f"rotations: expected ({T}, 3, 3), got {self.rotations.shape}")
        _check_rotations(self.rotations, "rotations")
        object.__setattr__(self, "_scale", self.sign / self.gain)
        object.__setattr__(self, "_rot_t", torch.from_numpy(np.ascontiguousarray(self.rotations)))

    # construction -------------------------------------------------------------------------
    @classmethod
    def nominal_for(cls, layout: Layout | None = None) -> "XelaCalibration":
        """Nominal offset, gain, sign and the nominal rotations of the module geometry."""
        layout = Layout.allegro_right() if layout is None else layout
        arrays = xela.allegro_right()
        rot = np.concatenate([arrays[n].rotations_np for n in layout.names])
        T = layout.num_taxels
        return cls(layout, np.full((T, 3), NOMINAL_OFFSET), _broadcast(NOMINAL_GAIN, T, "gain"),
                   _broadcast(NOMINAL_SIGN, T, "sign"), rot, True)

    def with_offset(self, offset) -> "XelaCalibration":
        """A copy with another offset ``(T, 3)`` (a tare); the rest unchanged."""
        return replace(self, offset=_broadcast(offset, self.layout.num_taxels, "offset"))

    def with_rotations(self, rotations) -> "XelaCalibration":
        """A copy with other taxel → sensor rotations ``(T, 3, 3)`` (calibrated ones)."""
        r = np.asarray(rotations.detach().cpu().numpy() if isinstance(rotations, torch.Tensor) else rotations,
                       dtype=np.float64)
        return replace(self, rotations=_check_rotations(r.copy(), "rotations"))

    def with_module_rotations(self, rotations: dict) -> "XelaCalibration":
        """A copy whose rotations of the named modules are replaced: ``{module: (N_m, 3, 3)}``,
        taxel → sensor in the module's taxel order (what ``copskin calibrate fit`` writes for one
        module, ``copskin.taxel_rotations/1``); every other module, and the offsets, gains, signs,
        drift and masks, unchanged."""
        rot = self.rotations.copy()
        for name, r in rotations.items():
            if name not in self.layout.names:
                raise ValueError(f"rotations: unknown module {name!r}; expected one of {list(self.layout.names)}")
            sl = self.layout.slice(name)
            r = np.asarray(r, dtype=np.float64)
            if r.shape != (sl.stop - sl.start, 3, 3):
                raise ValueError(f"rotations: module {name} has {sl.stop - sl.start} taxels, expected "
                                 f"({sl.stop - sl.start}, 3, 3) rotations, got shape {r.shape}")
            rot[sl] = _check_rotations(r, f"rotations of {name}")
        return self.with_rotations(rot)

    # the mapping --------------------------------------------------------------------------
    def counts_to_taxel_forces(self, counts, offset: np.ndarray | None = None, temp=None,
                               temp_ref=None) -> np.ndarray:
        """``(..., T, 3)`` counts → taxel-frame forces (N), float64; ``offset`` overrides.
        With ``temp (..., T)`` K and a reference (``temp_ref`` or the file's), the counts are
        temperature-corrected first (module docstring)."""
        off = self.offset if offset is None else offset
        c = np.asarray(counts, dtype=np.float64)
        ref = self.temp_ref if temp_ref is None else temp_ref
        if temp is not None and ref is not None and np.any(self.temp_coeff):
            c = c - self.temp_coeff * (np.asarray(temp, dtype=np.float64) - ref)[..., None]
        return (c - off) * self._scale

    def server_to_taxel_forces(self, calibrated) -> np.ndarray:
        """The server's ``calibrated`` ``(..., T, 3)`` N → the library's convention (× ``server_sign``)."""
        return np.asarray(calibrated, dtype=np.float64) * self.server_sign

    def taxel_to_sensor(self, forces_t) -> np.ndarray:
        """Taxel-frame forces ``(..., T, 3)`` → sensor-frame forces ``f_S = R_i f_T``."""
        f = torch.from_numpy(np.ascontiguousarray(forces_t, dtype=np.float64))
        return taxel_to_sensor(f, self._rot_t).numpy()

    def forces_to_counts(self, forces_s, offset: np.ndarray | None = None) -> np.ndarray:
        """Inverse map, float64 (not rounded): ``offset + sign · gain · (R_iᵀ f_S)``."""
        f = torch.from_numpy(np.ascontiguousarray(forces_s, dtype=np.float64))
        f_t = sensor_to_taxel(f, self._rot_t).numpy()
        return (self.offset if offset is None else offset) + f_t / self._scale

    # files --------------------------------------------------------------------------------
    def to_dict(self) -> dict:
        mods = {}
        for n in self.layout.names:
            sl = self.layout.slice(n)
            mods[n] = {"offset": self.offset[sl].tolist(), "gain": self.gain[sl].tolist(),
                       "sign": self.sign[sl].astype(int).tolist(), "rotations": self.rotations[sl].tolist()}
            if np.any(self.temp_coeff[sl]):
                mods[n]["temp_coeff"] = self.temp_coeff[sl].tolist()
            if np.any(self.masked[sl]):
                mods[n]["masked"] = np.flatnonzero(self.masked[sl]).tolist()
        d = {"format": FORMAT, "nominal": bool(self.nominal),
             "defaults": {"offset": NOMINAL_OFFSET, "gain": list(NOMINAL_GAIN),
                          "sign": [int(s) for s in NOMINAL_SIGN]}}
        server = {"use_calibrated": bool(self.use_server), "calibrated_sign": [int(v) for v in self.server_sign]}
        if self.layout.explicit_keys:
            server["sensor_keys"] = {str(k): v for k, v in self.layout.sensor_keys.items()}
        d["server"] = server
        if self.temp_ref is not None:
            d["temperature"] = {"ref_k": self.temp_ref.tolist()}
        d["modules"] = mods
        return d

    def save(self, path: str | os.PathLike) -> None:
        """Write the YAML file atomically (temp file, fsync, rename)."""
        atomic_write_text(path, yaml.safe_dump(self.to_dict(), sort_keys=False, width=120))

    @classmethod
    def from_dict(cls, d: dict, layout: Layout | None = None) -> "XelaCalibration":
        if not isinstance(d, dict) or d.get("format") != FORMAT:
            raise ValueError(f"calibration: expected a mapping with format: {FORMAT}")
        server = d.get("server") or {}
        if not isinstance(server, dict):
            raise ValueError("server: expected a mapping")
        if layout is None:
            keys = server.get("sensor_keys")
            layout = Layout.allegro_right(sensor_keys=keys) if keys else Layout.allegro_right()
        base = cls.nominal_for(layout)
        defaults = d.get("defaults") or {}
        mods = d.get("modules") or {}
        if not isinstance(mods, dict):
            raise ValueError("calibration modules: expected a mapping name -> values")
        unknown = [n for n in mods if n not in layout.names]
        if unknown:
            raise ValueError(f"calibration modules: unknown module names {unknown}")
        arrs = {k: getattr(base, k).copy() for k in ("offset", "gain", "sign", "rotations")}
        nominal = bool(d.get("nominal", True))
        temp_coeff = np.zeros((layout.num_taxels, 3))
        masked = np.zeros(layout.num_taxels, dtype=bool)
        for n in layout.names:
            sl = layout.slice(n)
            cnt = sl.stop - sl.start
            m = mods.get(n) or {}
            if "temp_coeff" in m:
                temp_coeff[sl] = _broadcast(m["temp_coeff"], cnt, f"modules.{n}.temp_coeff")
            if m.get("masked"):
                idx = m["masked"]
                if not isinstance(idx, list) or not all(isinstance(k, int) and 0 <= k < cnt for k in idx):
                    raise ValueError(f"modules.{n}.masked: expected a list of taxel indices in 0..{cnt - 1}")
                masked[sl.start + np.asarray(idx, dtype=np.int64)] = True
            for k, dflt in (("offset", NOMINAL_OFFSET), ("gain", NOMINAL_GAIN), ("sign", NOMINAL_SIGN)):
                arrs[k][sl] = _broadcast(m.get(k, defaults.get(k, dflt)), cnt, f"modules.{n}.{k}")
            if "rotations" in m:
                r = np.asarray(m["rotations"], dtype=np.float64)
                if r.shape != (cnt, 3, 3):
                    raise ValueError(f"modules.{n}.rotations: expected ({cnt}, 3, 3), got {r.shape}")
                arrs["rotations"][sl] = _check_rotations(r, f"modules.{n}.rotations")
        temp = d.get("temperature") or {}
        ref = temp.get("ref_k") if isinstance(temp, dict) else None
        if ref is not None:
            ref = np.asarray(ref, dtype=np.float64)
            if ref.shape not in ((), (layout.num_taxels,)):
                raise ValueError(f"temperature.ref_k: expected a scalar or {layout.num_taxels} values")
        use = server.get("use_calibrated", False)
        if not isinstance(use, bool):
            raise ValueError(f"server.use_calibrated: expected true or false, got {use!r}")
        return cls(layout, arrs["offset"], arrs["gain"], arrs["sign"], arrs["rotations"], nominal,
                   temp_coeff, ref, use, server.get("calibrated_sign"), masked)

    @classmethod
    def load(cls, path: str | os.PathLike, layout: Layout | None = None) -> "XelaCalibration":
        """Read a calibration YAML file (see the module docstring)."""
        with open(path) as fh:
            d = yaml.safe_load(fh)
        try:
            return cls.from_dict(d, layout)
        except ValueError as e:
            raise ValueError(f"calibration file {os.fspath(path)}: {e}") from None
