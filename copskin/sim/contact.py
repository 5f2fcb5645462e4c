"""Simulated CoP: MuJoCo's per-module netforce contact sensors → force and point in each
module's sensor frame ``S``, for any batch of simulations at once.

Each ``contact/<module>`` sensor (see :mod:`copskin.robot.allegro`) holds 7 numbers:
``found`` (matched contacts), ``force_w`` (3, world frame, the force acting on the pad) and
``point_w`` (3, world, the contact points' centroid weighted by each contact force's norm —
the simulator's centre of pressure). With the module frame ``(o_S, R_S)`` from the site
``module/<module>`` (``R_S`` maps ``S`` to world):

    f_S = R_Sᵀ f_W,        p_S = R_Sᵀ (p_W − o_S).

Normal-only (the paper's default, in simulation as on hardware): ``f_S ← (f_S · n) n`` with
``n`` the inward unit normal of the module's sensing surface at ``p_S``
(:func:`copskin.robot.pads.pad_normals`: ``(0, 0, −1)`` on flat patches, the tactile core's
surface fit on curved tips). ``normal_only=False`` keeps the full 3D force (with shear).

No contact: ``active`` is False and force, point are exactly 0 (never NaN). Shapes: any
leading batch shape ``(...)``; per module the outputs are ``(..., M, 3)`` and ``(..., M)``
with ``M`` the modules in :attr:`SimCoP.modules` order. numpy float64 in, numpy out;
``torch.from_numpy`` makes tensors without a copy.
"""

from __future__ import annotations

from dataclasses import dataclass
import weakref
from typing import Sequence

import numpy as np

from copskin.robot.allegro import CONTACT_DIM
from copskin.robot.hand_data import MODULE_ORDER, MODULE_PLACEMENTS
from copskin.robot.pads import pad_normals

__all__ = ["SimContact", "SimCoP"]

#: batches whose sensor and site fields were bound (by any reader) before stepping
_BOUND: "weakref.WeakSet" = weakref.WeakSet()


@dataclass(frozen=True)
class SimContact:
    """Per-module simulated CoP. ``force``/``point``/``normal`` ``(..., M, 3)`` in each module's
    frame ``S`` (N, m); ``active`` ``(..., M)`` bool; ``force_w``/``point_w`` the raw world-frame
    sensor values (zero where inactive); ``found`` ``(..., M)`` the matched contact counts."""

    force: np.ndarray
    point: np.ndarray
    normal: np.ndarray
    active: np.ndarray
    force_w: np.ndarray
    point_w: np.ndarray
    found: np.ndarray


class SimCoP:
    """Read the hand's contact sensors as CoP in sensor frames.

    Args:
        model: an ``MjModel`` built from :func:`copskin.robot.allegro.build` (plus a task).
        modules: the modules to read (default: every module that has a ``contact/`` sensor,
            in the canonical order).
        normal_only: keep only the surface-normal component of the force (paper default).
        eps: a module is active when ``found > 0`` and ``‖f‖ > eps`` (N).
    """

    def __init__(self, model, modules: Sequence[str] | None = None, normal_only: bool = True,
                 eps: float = 0.0):
        import mujoco

        if not eps >= 0:
            raise ValueError(f"SimCoP eps: expected a force threshold >= 0 (N), got {eps}")
        if modules is None:
            modules = [m for m in MODULE_ORDER
                       if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, f"contact/{m}") >= 0]
        modules = tuple(modules)
        if not modules:
            raise ValueError("SimCoP modules: the model has no contact/<module> sensors")
        adr, site = [], []
        for m in modules:
            if m not in MODULE_PLACEMENTS:
                raise ValueError(f"SimCoP modules: unknown module {m!r}; expected names from {MODULE_ORDER}")
            sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, f"contact/{m}")
            if sid < 0:
                raise ValueError(f"SimCoP modules: the model has no sensor 'contact/{m}'")
            if model.sensor_dim[sid] != CONTACT_DIM:
                raise ValueError(f"SimCoP: sensor contact/{m} has {model.sensor_dim[sid]} values, expected "
                                 f"{CONTACT_DIM} (found, force, pos)")
            adr.append(model.sensor_adr[sid])
            site.append(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, f"module/{m}"))
        if min(site) < 0:
            raise ValueError("SimCoP: the model lacks module/<module> sites")
        self.modules = modules
        self.normal_only = bool(normal_only)
        self.eps = float(eps)
        self.nsensordata = int(model.nsensordata)
        self.nsite = int(model.nsite)
        self._adr = np.asarray(adr, dtype=np.int64)
        self._site = np.asarray(site, dtype=np.int64)
        kinds = [MODULE_PLACEMENTS[m].kind for m in modules]
        self._groups = {k: np.array([i for i, kk in enumerate(kinds) if kk == k]) for k in sorted(set(kinds))}
        self._cop_models = None

    # ------------------------------------------------------------------------------------
    def __call__(self, sensordata, site_xpos, site_xmat) -> SimContact:
        """``sensordata (..., nsensordata)``, ``site_xpos (..., nsite, 3)``, ``site_xmat
        (..., nsite, 9)`` (MjData fields, or ``Batch.bind`` arrays) → :class:`SimContact`."""
        sd = np.asarray(sensordata, dtype=np.float64)
        xpos = np.asarray(site_xpos, dtype=np.float64)
        xmat = np.asarray(site_xmat, dtype=np.float64)
        if sd.shape[-1:] != (self.nsensordata,):
            raise ValueError(f"SimCoP sensordata: expected shape (..., {self.nsensordata}), got {sd.shape}")
        if xpos.shape[-2:] != (self.nsite, 3):
            raise ValueError(f"SimCoP site_xpos: expected shape (..., {self.nsite}, 3), got {xpos.shape}")
        if xmat.shape[-2:] != (self.nsite, 9):
            raise ValueError(f"SimCoP site_xmat: expected shape (..., {self.nsite}, 9), got {xmat.shape}")
        idx = self._adr[:, None] + np.arange(CONTACT_DIM)  # (M, 7)
        raw = sd[..., idx]  # (..., M, 7)
        found = raw[..., 0]
        force_w, point_w = raw[..., 1:4], raw[..., 4:7]
        origin = xpos[..., self._site, :]  # (..., M, 3)
        R = xmat[..., self._site, :].reshape(*xmat.shape[:-2], len(self._site), 3, 3)
        force = np.einsum("...ji,...j->...i", R, force_w)
        point = np.einsum("...ji,...j->...i", R, point_w - origin)
        active = (found > 0) & (np.linalg.norm(force_w, axis=-1) > self.eps)
        point = np.where(active[..., None], point, 0.0)
        normal = np.zeros_like(point)
        for kind, cols in self._groups.items():
            normal[..., cols, :] = pad_normals(kind, point[..., cols, :])
        if self.normal_only:
            force = np.einsum("...i,...i->...", force, normal)[..., None] * normal
        mask = active[..., None]
        return SimContact(force=np.where(mask, force, 0.0), point=point, normal=normal, active=active,
                          force_w=np.where(mask, force_w, 0.0), point_w=np.where(mask, point_w, 0.0),
                          found=found)

    def from_data(self, data) -> SimContact:
        """Read one ``MjData`` (after ``mj_forward`` / ``mj_step``)."""
        return self(data.sensordata, data.site_xpos, data.site_xmat)

    def bind_batch(self, batch) -> None:
        """Register the fields this reader needs (``sensordata``, ``site_xpos``, ``site_xmat``)
        with a ``mujoco.batch.Batch``. Call it once *before* stepping: a batch copies out only
        the output fields bound before its last call, so a field bound later reads zeros."""
        for name in ("sensordata", "site_xpos", "site_xmat"):
            batch.bind(name)
        _BOUND.add(batch)

    def from_batch(self, batch) -> SimContact:
        """Read every simulation of a ``mujoco.batch.Batch`` (its bound arrays, no Python loop).

        Needs :meth:`bind_batch` before the batch's last step. As with ``mj_step``, sensors
        after ``batch.step()`` describe the state before the last substep; step with
        ``stage=mujoco.mjtStage.mjSTAGE_ACC`` or run ``batch.forward()`` for the current state."""
        if batch not in _BOUND:
            raise ValueError("SimCoP.from_batch batch: call bind_batch(batch) once before stepping; a field "
                             "bound after the last step reads zeros")
        return self(batch.bind("sensordata"), batch.bind("site_xpos"), batch.bind("site_xmat"))

    # ------------------------------------------------------------------------------------
    def taxels(self, contact: SimContact, arrays=None, **cop_kwargs) -> dict:
        """The ``taxel`` baseline in simulation: ``cop_to_taxels`` of the simulated CoP.

        Returns ``{module: (..., N_m, 3)}`` torch float64 taxel forces in each module's sensor
        frame, in :attr:`modules` order (zero for inactive modules: the map is linear in the
        force). Uses :class:`copskin.tactile.multi.MultiCoPModel` (one batched call per module
        type) over ``arrays`` (default ``copskin.tactile.xela.allegro_right()``);
        ``cop_kwargs`` go to it (``sigma_per_pitch``, ...)."""
        import torch

        from copskin.tactile.multi import MultiCoPModel

        key = (id(arrays), tuple(sorted(cop_kwargs.items())))
        if self._cop_models is None or self._cop_models[0] != key:
            if arrays is None:
                from copskin.tactile.xela import allegro_right

                arrays = allegro_right()
            missing = [m for m in self.modules if m not in arrays]
            if missing:
                raise ValueError(f"SimCoP.taxels arrays: missing modules {missing}")
            self._cop_models = (key, MultiCoPModel([arrays[m] for m in self.modules], **cop_kwargs))
        model = self._cop_models[1]
        f = torch.from_numpy(np.ascontiguousarray(contact.force))
        p = torch.from_numpy(np.ascontiguousarray(contact.point))
        return dict(zip(self.modules, model.cop_to_taxels(f, p)))
