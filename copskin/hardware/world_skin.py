"""The emulated world's skin (:class:`WorldSkin`, :func:`world_response`), apart from the world
(:mod:`.world`) so that the emulator's ``--world`` option can serve it without the world.

:class:`WorldSkin`: sensor-frame taxel forces per observed module from the simulated CoP —
``elastic`` (:func:`copskin.calibration.response.elastic_taxel_forces`, kernel, in
press-calibrated units) or ``mapping`` (``cop_to_taxels``) — then counts through a
:class:`~.sources.TaxelResponse` with the skin's true parameters (rotations, gains, offsets,
noise, dead taxels) and the temperature drift ``coeff · (T(t) − T_start)``.
"""

from __future__ import annotations

import numpy as np
import torch

from copskin.calibration.response import ElasticLayer, elastic_taxel_forces, press_scale
from copskin.tactile import xela
from copskin.tactile.multi import MultiCoPModel

from .calibration import XelaCalibration
from .protocol import Layout
from .sources import TaxelResponse, perturbed_rotations
from .world_config import WorldConfig

__all__ = ["WorldSkin", "world_response"]


class WorldSkin:
    """The world's skin (module docstring): ``forces(contact) → (T, 3)`` N in module order,
    ``counts(forces, t) → (T, 3)`` uint16.

    Args:
        cfg: the world (``cfg.skin`` and ``cfg.seed`` are used).
        modules: the modules the simulation senses (the rest read idle counts).
        trial: offsets the noise seed (the skin's parameters depend on ``cfg.seed`` only).
        layout: the stream layout (default the right hand's 368 taxels).
    """

    def __init__(self, cfg: WorldConfig, modules, trial: int = 0, layout: Layout | None = None):
        cfg.validate()
        s = cfg.skin
        self.cfg, self.layout = s, Layout.allegro_right() if layout is None else layout
        self.modules = tuple(modules)
        arrays = xela.allegro_right()
        bad = [m for m in self.modules if m not in self.layout.names]
        if bad:
            raise ValueError(f"modules: {bad} are not in the layout")
        self.arrays = [arrays[m] for m in self.modules]
        self.response = world_response(cfg, trial, self.layout)
        self.truth, self.dead = self.response.truth, self.response.dead
        self._slices = [self.layout.slice(m) for m in self.modules]
        if s.response == "elastic":
            self.layer = ElasticLayer(depth_per_pitch=s.elastic_depth_per_pitch,
                                      contact_radius=s.elastic_contact_radius, quad=s.elastic_quad,
                                      kind="kernel", press_calibrated=False)
            self.layer.validate()
            # modules of one geometry (the four fingertips) share one batched kernel call
            self._groups = []
            for j, a in enumerate(self.arrays):
                g = next((g for g in self._groups if _same_geometry(self.arrays[g[0]], a)), None)
                if g is None:
                    self._groups.append([j])
                else:
                    g.append(j)
            self._scale = [press_scale(a, self.layer) for a in self.arrays]
        else:
            self._mapping = MultiCoPModel(self.arrays)

    @staticmethod
    def true_calibration(cfg: WorldConfig, layout: Layout | None = None) -> XelaCalibration:
        """The skin's true parameters as a calibration file would hold them (what a perfect
        bring-up measures): offsets, gains, rotations, the drift coefficients with
        ``temp_ref = temp_start_k``, dead taxels masked. A function of ``cfg.skin`` and ``cfg.seed``."""
        s = cfg.skin
        nominal = XelaCalibration.nominal_for(layout)
        T = nominal.layout.num_taxels
        rng = np.random.default_rng([cfg.seed, 0])
        offset = nominal.offset + rng.uniform(-s.offset_spread, s.offset_spread, (T, 3))
        offset[:, 2] += s.idle_z_counts
        gain = nominal.gain * rng.uniform(1 - s.gain_spread, 1 + s.gain_spread, (T, 3))
        rot = perturbed_rotations(nominal.rotations, s.rotation_deg, rng) if s.rotation_deg > 0 else nominal.rotations
        coeff = (rng.normal(0.0, s.temp_coeff_counts_per_k, (T, 3)) if s.temp_coeff_counts_per_k > 0
                 else np.zeros((T, 3)))
        dead = np.random.default_rng([cfg.seed, 1]).random(T) < s.dead_fraction
        exact = (s.offset_spread == 0 and s.idle_z_counts == 0 and s.gain_spread == 0 and s.rotation_deg == 0)
        return XelaCalibration(nominal.layout, offset, gain, nominal.sign.copy(), rot, nominal=exact,
                               temp_coeff=coeff, temp_ref=np.full(T, s.temp_start_k), masked=dead)

    def forces(self, contact) -> np.ndarray:
        """``(T, 3)`` sensor-frame taxel forces (N) from a :class:`~copskin.sim.contact.SimContact`
        of :attr:`modules` (unbatched: ``force (M, 3)``); zero on modules without contact."""
        out = np.zeros((self.layout.num_taxels, 3))
        active = np.asarray(contact.active, dtype=bool)
        if not active.any():
            return out
        if self.cfg.response == "elastic":
            on = np.flatnonzero(active)
            for group in self._groups:  # one batched call per module geometry
                js = [j for j in on if j in group]
                if not js:
                    continue
                f = elastic_taxel_forces(torch.from_numpy(contact.force[js]), torch.from_numpy(contact.point[js]),
                                         torch.from_numpy(contact.normal[js]), self.arrays[js[0]], self.layer)
                for b, j in enumerate(js):
                    out[self._slices[j]] = self._scale[j] * f[b].numpy()
        else:
            with torch.no_grad():
                per = self._mapping.cop_to_taxels(torch.from_numpy(np.ascontiguousarray(contact.force)),
                                                  torch.from_numpy(np.ascontiguousarray(contact.point)))
            for j in np.flatnonzero(active):
                out[self._slices[j]] = per[j].numpy()
        return out

    def temperature(self, t: float) -> float:
        return self.cfg.temperature(t)

    def counts(self, forces_s, t: float) -> np.ndarray:
        """Counts ``(T, 3)`` uint16 of sensor-frame forces at trial time ``t`` (drift included)."""
        return self.response.counts(forces_s, temp=np.full(self.layout.num_taxels, self.temperature(t)))[0]


def _same_geometry(a, b) -> bool:
    return (a.num_taxels == b.num_taxels and float(a.pitch) == float(b.pitch)
            and torch.equal(a.positions, b.positions) and torch.equal(a.normals, b.normals))


def world_response(cfg: WorldConfig, trial: int = 0, layout: Layout | None = None) -> TaxelResponse:
    """The world's skin as a :class:`~.sources.TaxelResponse`: its true calibration
    (:meth:`WorldSkin.true_calibration`), ``noise_counts``, dead taxels reading 0; the noise
    seed takes ``trial``. (``copskin emulate --world`` serves it too.)"""
    cfg.validate()
    truth = WorldSkin.true_calibration(cfg, layout)
    dead = truth.masked.copy()
    return TaxelResponse(truth, noise=cfg.skin.noise_counts, dead=dead, dead_value=0,
                         seed=int(np.random.default_rng([cfg.seed, 2, trial]).integers(2 ** 31)))
