"""Frame sources for the XELA emulator: what the emulated skin reports, tick by tick.

Two levels, so that any force generator (a script today, the MuJoCo hand later) reuses the
same sensor model:

* :class:`ForceSource` — sensor-frame taxel forces ``(T, 3)`` N in module order per tick.
  :class:`ScriptedPresses` (presses made with the CoP model, no MuJoCo) and
  :class:`StaticForces` are the implementations here; :class:`copskin.hardware.sim.SimForces`
  is the MuJoCo one (one simulation serving both the XELA stream and the emulated hand). Any
  other generator implements ``forces(index, t)`` and plugs into :class:`ResponseSource`.
* :class:`FrameSource` — counts ``(T, 3)`` uint16 (and optionally server-calibrated newtons)
  per tick: :class:`ResponseSource` (a :class:`ForceSource` seen through a
  :class:`TaxelResponse`) and :class:`ReplaySource` (a recording's raw counts).

Taxel response model (per taxel ``i``, axis ``a``; the exact inverse of the client's map):
``f_T = R_iᵀ f_S`` with the skin's *true* rotations (:func:`~copskin.tactile.cop.sensor_to_taxel`),
``counts = round(offset + sign · gain · f_T + noise)`` clipped to [0, 65535], noise
``N(0, noise²)`` counts; a *dead* taxel reads the constant ``dead_value``, a *masked* taxel
reads ``offset + noise`` whatever the force.
"""

from __future__ import annotations

import abc
import math

import numpy as np
import torch

from .calibration import XelaCalibration
from .protocol import Layout
from .recorder import read_recording
from ..tactile import xela
from ..tactile.cop import CoPModel
from ..tactile.surface import DELTA_PER_PITCH, idw_normal

__all__ = ["ForceSource", "FrameSource", "TaxelResponse", "ResponseSource", "ScriptedPresses",
           "StaticForces", "ReplaySource", "perturbed_rotations"]

FINGERTIPS = ("index_tip", "middle_tip", "ring_tip", "thumb_tip")


class ForceSource(abc.ABC):
    """Sensor-frame taxel forces per tick (see the module docstring)."""

    layout: Layout

    @abc.abstractmethod
    def forces(self, index: int, t: float) -> np.ndarray:
        """``(T, 3)`` float64 N, module order, for tick ``index`` at Unix time ``t``."""


class FrameSource(abc.ABC):
    """Counts per tick; ``rate`` (Hz) is the source's natural rate or ``None``."""

    layout: Layout
    rate: float | None = None

    @abc.abstractmethod
    def frame(self, index: int, t: float) -> tuple[np.ndarray, np.ndarray | None]:
        """``(counts (T, 3) uint16, calibrated (T, 3) float64 N in taxel frames or None)``."""


def perturbed_rotations(rotations: np.ndarray, angle_deg: float, rng: np.random.Generator) -> np.ndarray:
    """``R_i · exp([θ_i u_i]×)``: each taxel frame turned by ``angle_deg`` about a random axis."""
    u = rng.normal(size=(len(rotations), 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    th = math.radians(angle_deg)
    k = np.zeros((len(u), 3, 3))
    k[:, 0, 1], k[:, 0, 2], k[:, 1, 2] = -u[:, 2], u[:, 1], -u[:, 0]
    k = k - k.transpose(0, 2, 1)
    d = np.eye(3) + math.sin(th) * k + (1 - math.cos(th)) * k @ k
    return np.einsum("nij,njk->nik", rotations, d)


class TaxelResponse:
    """Sensor-frame forces → counts through a skin's true parameters (``truth``).

    Args:
        truth: the skin's real offset, gain, sign and rotations (what a perfect calibration
            file would hold).
        noise: per-axis Gaussian noise, standard deviation in counts (≥ 0).
        dead: ``(T,)`` bool taxels stuck at ``dead_value``; masked: ``(T,)`` bool taxels that
            never respond.
        emit_calibrated: also return the true taxel-frame forces (the server's ``calibrated``).
        calibrated_sign: per-axis sign of the server's convention relative to the library's
            (``calibrated = calibrated_sign · f_T``; real servers differ, see the calibration docs).
        seed: noise generator seed.
    """

    def __init__(self, truth: XelaCalibration, noise: float = 0.0, dead=None, masked=None,
                 dead_value: int = 0, emit_calibrated: bool = False, seed: int = 0, calibrated_sign=(1, 1, 1)):
        if not isinstance(truth, XelaCalibration):
            raise ValueError(f"truth: expected an XelaCalibration, got {type(truth).__name__}")
        if not (noise >= 0 and math.isfinite(noise)):
            raise ValueError(f"noise: expected a finite standard deviation >= 0 counts, got {noise}")
        if not 0 <= int(dead_value) <= 0xFFFF:
            raise ValueError(f"dead_value: expected counts in [0, 65535], got {dead_value}")
        T = truth.layout.num_taxels
        self.truth, self.layout, self.noise = truth, truth.layout, float(noise)
        self.dead = self._mask(dead, T, "dead")
        self.masked = self._mask(masked, T, "masked")
        self.dead_value, self.emit_calibrated = int(dead_value), bool(emit_calibrated)
        self.calibrated_sign = np.asarray(calibrated_sign, dtype=np.float64)
        if self.calibrated_sign.shape != (3,) or not np.all(np.abs(self.calibrated_sign) == 1):
            raise ValueError(f"calibrated_sign: expected [sx, sy, sz] of +-1, got {calibrated_sign!r}")
        self.rng = np.random.default_rng(seed)

    @staticmethod
    def _mask(m, T: int, what: str) -> np.ndarray:
        if m is None:
            return np.zeros(T, dtype=bool)
        m = np.asarray(m)
        if m.shape != (T,) or m.dtype != bool:
            raise ValueError(f"{what}: expected a bool array of shape ({T},), got {m.dtype} {m.shape}")
        return m.copy()

    @classmethod
    def randomized(cls, seed: int = 0, layout: Layout | None = None, offset_spread: float = 1500.0,
                   gain_spread: float = 0.2, rotation_deg: float = 8.0, noise: float = 3.5,
                   dead_fraction: float = 0.0, masked_fraction: float = 0.0, **kw) -> "TaxelResponse":
        """A skin that differs from nominal: offsets ``32768 + U(±offset_spread)``, gains
        ``700 · U(1 ± gain_spread)``, rotations turned by ``rotation_deg``, ``noise`` counts
        (3.5 counts ≈ 5 mN at 700 counts/N), random dead and masked taxels."""
        nominal = XelaCalibration.nominal_for(layout)
        rng = np.random.default_rng(seed)
        T = nominal.layout.num_taxels
        truth = XelaCalibration(
            nominal.layout, nominal.offset + rng.uniform(-offset_spread, offset_spread, (T, 3)),
            nominal.gain * rng.uniform(1 - gain_spread, 1 + gain_spread, (T, 3)), nominal.sign.copy(),
            perturbed_rotations(nominal.rotations, rotation_deg, rng), nominal=False)
        dead = rng.random(T) < dead_fraction
        masked = (rng.random(T) < masked_fraction) & ~dead
        return cls(truth, noise=noise, dead=dead, masked=masked, seed=seed + 1, **kw)

    def counts(self, forces_s, temp=None) -> tuple[np.ndarray, np.ndarray | None]:
        """``(T, 3)`` sensor-frame forces → ``(counts uint16, calibrated or None)``. With
        ``temp (T,)`` K and a ``truth.temp_ref``, the counts drift by
        ``truth.temp_coeff · (temp − temp_ref)`` (the inverse of the client's correction)."""
        f = np.asarray(forces_s, dtype=np.float64)
        if f.shape != (self.layout.num_taxels, 3) or not np.all(np.isfinite(f)):
            raise ValueError(f"forces_s: expected finite ({self.layout.num_taxels}, 3) N, got {f.shape}")
        f = np.where(self.masked[:, None], 0.0, f)
        c = self.truth.forces_to_counts(f)
        if temp is not None and self.truth.temp_ref is not None:
            tk = np.asarray(temp, dtype=np.float64)
            if tk.shape != (self.layout.num_taxels,) or not np.all(np.isfinite(tk)):
                raise ValueError(f"temp: expected finite ({self.layout.num_taxels},) K, got {tk.shape}")
            c = c + self.truth.temp_coeff * (tk - self.truth.temp_ref)[:, None]
        if self.noise > 0:
            c = c + self.rng.normal(0.0, self.noise, c.shape)
        c = np.clip(np.rint(c), 0, 0xFFFF).astype(np.uint16)
        c[self.dead] = self.dead_value
        cal = None
        if self.emit_calibrated:
            cal = (c.astype(np.float64) - self.truth.offset) * (self.truth.sign / self.truth.gain) * self.calibrated_sign
        return c, cal


class ResponseSource(FrameSource):
    """A :class:`ForceSource` seen through a :class:`TaxelResponse`."""

    def __init__(self, forces: ForceSource, response: TaxelResponse, rate: float | None = None):
        if forces.layout.num_taxels != response.layout.num_taxels:
            raise ValueError("forces and response: layouts differ")
        self.force_source, self.response, self.layout, self.rate = forces, response, response.layout, rate

    def frame(self, index: int, t: float):
        return self.response.counts(self.force_source.forces(index, t))


class StaticForces(ForceSource):
    """The same forces ``(T, 3)`` every tick (zeros by default: the hand at rest)."""

    def __init__(self, forces=None, layout: Layout | None = None):
        self.layout = Layout.allegro_right() if layout is None else layout
        T = self.layout.num_taxels
        f = np.zeros((T, 3)) if forces is None else np.asarray(forces, dtype=np.float64)
        if f.shape != (T, 3) or not np.all(np.isfinite(f)):
            raise ValueError(f"forces: expected finite ({T}, 3) N, got {f.shape}")
        self.value = f.copy()

    def forces(self, index: int, t: float) -> np.ndarray:
        return self.value


class ScriptedPresses(ForceSource):
    """Smooth presses on some modules, made with the CoP model (no MuJoCo needed).

    Module ``m`` (phase ``φ_m = 2π m / M``) at tick ``index`` (time ``τ = index / rate``):
    magnitude ``F = peak · ½(1 − cos(2π τ / period + φ_m))``; point on a circle of radius
    ``0.25 · extent`` around the taxel centroid, angle ``2π τ / period + φ_m``, projected onto the
    taxel surface; force ``F n(p) + shear · F t`` with ``n`` the inward surface normal and ``t`` a
    unit tangent; taxel forces ``CoPModel(array).cop_to_taxels(force, point)`` (sensor frame).
    Deterministic: a function of ``index`` only.
    """

    def __init__(self, modules=FINGERTIPS, peak: float = 1.5, period: float = 2.0, shear: float = 0.2,
                 rate: float = 100.0, layout: Layout | None = None):
        self.layout = Layout.allegro_right() if layout is None else layout
        arrays = xela.allegro_right()
        bad = [m for m in modules if m not in self.layout.names]
        if bad or not modules:
            raise ValueError(f"modules: expected names from {self.layout.names}, got unknown {bad}")
        for name, v in (("peak", peak), ("period", period), ("rate", rate)):
            if not (v > 0 and math.isfinite(v)):
                raise ValueError(f"{name}: expected a positive finite number, got {v}")
        self.modules, self.peak, self.period, self.shear, self.rate = tuple(modules), peak, period, shear, rate
        self._models = {m: CoPModel(arrays[m], learnable=False) for m in self.modules}

    def press(self, module: str, index: int) -> tuple[torch.Tensor, torch.Tensor]:
        """The contact ``(force (3,), point (3,))`` of ``module`` at tick ``index`` (sensor frame)."""
        j = self.modules.index(module)
        arr = self._models[module].array
        pos = arr.positions
        ang = 2 * math.pi * (index / self.rate) / self.period + 2 * math.pi * j / len(self.modules)
        c = pos.mean(0)
        radius = 0.25 * float((pos - c).norm(dim=-1).max())
        nrm = idw_normal(c, pos, arr.normals, DELTA_PER_PITCH * arr.pitch)
        t1 = torch.linalg.cross(nrm, torch.tensor([1.0, 0.0, 0.0], dtype=pos.dtype))
        if float(t1.norm()) < 0.1:
            t1 = torch.linalg.cross(nrm, torch.tensor([0.0, 1.0, 0.0], dtype=pos.dtype))
        t1 = t1 / t1.norm()
        t2 = torch.linalg.cross(nrm, t1)
        point = arr.project_to_surface(c + radius * (math.cos(ang) * t1 + math.sin(ang) * t2))
        n = idw_normal(point, pos, arr.normals, DELTA_PER_PITCH * arr.pitch)
        mag = self.peak * 0.5 * (1 - math.cos(ang))
        tang = torch.linalg.cross(n, t1)
        tang = tang / tang.norm().clamp_min(1e-12)
        return mag * n + self.shear * mag * tang, point

    def forces(self, index: int, t: float) -> np.ndarray:
        out = np.zeros((self.layout.num_taxels, 3))
        for m in self.modules:
            force, point = self.press(m, index)
            out[self.layout.slice(m)] = self._models[m].cop_to_taxels(force, point).detach().numpy()
        return out


class ReplaySource(FrameSource):
    """Replays the raw ``counts`` of a recording (see :mod:`.recorder`), looping if ``loop``.
    ``rate`` is the recording's median frame rate (from its ``time`` dataset)."""

    def __init__(self, path, loop: bool = True, layout: Layout | None = None):
        rec = read_recording(path)
        self.layout = Layout.allegro_right() if layout is None else layout
        if "counts" not in rec.data:
            raise ValueError(f"path: recording {path} has no 'counts' dataset to replay")
        counts = rec.data["counts"]
        if counts.ndim != 3 or counts.shape[1:] != (self.layout.num_taxels, 3) or len(counts) == 0:
            raise ValueError(f"path: 'counts' has shape {counts.shape}, expected (F>0, {self.layout.num_taxels}, 3)")
        if rec.attrs.get("taxel_order", "modules") != "modules":
            raise ValueError(f"path: counts are in {rec.attrs.get('taxel_order')!r} order, expected 'modules'")
        self.counts = counts.astype(np.uint16)
        self.loop = bool(loop)
        t = rec.data.get("time")
        dt = np.diff(t) if t is not None and len(t) > 1 else np.zeros(0)
        dt = dt[dt > 0]
        self.rate = float(1.0 / np.median(dt)) if len(dt) else None

    def __len__(self) -> int:
        return len(self.counts)

    def frame(self, index: int, t: float):
        if index >= len(self.counts) and not self.loop:
            raise StopIteration
        return self.counts[index % len(self.counts)], None
