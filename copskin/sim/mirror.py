"""A device backend seen through host (CPU, float64) tensors: what today's tasks consume.

The tasks (:mod:`copskin.tasks`) keep their buffers, CoP mapping and observation pipeline on
the CPU in float64 and treat :attr:`Backend.qpos` & co. as writable CPU views.
:class:`HostMirror` wraps a device backend (:class:`~copskin.sim.warp_backend.WarpBackend`)
and keeps a host copy of its state, outputs and written model fields:

* before every device call (``step``, ``reset``, ``forward``, ``set_const``) the host state
  ``qpos (N, nq)``, ``qvel (N, nv)``, ``ctrl (N, nu)`` and the model fields written since the
  last call are copied to the device;
* after it, the state is copied back, and each bound output when it is next read (float32
  values widened to float64, so a round trip is exact).

So each control step costs one host→device and one device→host copy of the state and of the
outputs the task reads (:attr:`HostMirror.bytes_h2d` / :attr:`HostMirror.bytes_d2h` count
them); the physics itself stays on the device. Moving the task layer onto
the device removes these copies (docs/gpu.md).

:meth:`field` returns a live float64 numpy array, as ``BatchBackend.field`` does: write into
it and the values reach the device at the next call. :attr:`batch` is the mirror itself, with
the three ``mujoco.batch.Batch`` members that the randomization helpers use
(``nsim``, ``expand(name)``, ``set_const()``).
"""

from __future__ import annotations

import numpy as np
import torch

from ._shared import _SETCONST_FIELDS, _ids_np

__all__ = ["HostMirror"]


class HostMirror:
    """Host float64 views over a device backend ``dev`` (module docstring).

    Args:
        dev: a backend with torch views on its device (:class:`WarpBackend`).
        outputs: the output fields to mirror (a subset of those ``dev`` binds).
    """

    def __init__(self, dev, outputs=("sensordata",)):
        self.dev = dev
        self.model = dev.model
        self.num_envs = dev.num_envs
        self.device = "cpu"
        self.qpos = torch.zeros(tuple(dev.qpos.shape), dtype=torch.float64)
        self.qvel = torch.zeros(tuple(dev.qvel.shape), dtype=torch.float64)
        self.ctrl = torch.zeros(tuple(dev.ctrl.shape), dtype=torch.float64)
        self._out = {name: torch.zeros(tuple(dev.read(name).shape), dtype=torch.float64)
                     for name in dict.fromkeys(outputs) if name not in ("qpos", "qvel", "ctrl")}
        self._fields: dict[str, np.ndarray] = {}
        self._dirty: set[str] = set()
        self._stale: set[str] = set()
        #: bytes copied host→device and device→host so far (state, outputs, model fields)
        self.bytes_h2d = 0
        self.bytes_d2h = 0
        self._pull()

    @property
    def batch(self):
        return self

    @property
    def nsim(self) -> int:
        return self.num_envs

    @property
    def diverged_total(self) -> int:
        return self.dev.diverged_total

    # ------------------------------------------------------------------------------------
    def _push(self) -> None:
        d = self.dev
        for src, dst in ((self.qpos, d.qpos), (self.qvel, d.qvel), (self.ctrl, d.ctrl)):
            dst.copy_(src)
            self.bytes_h2d += dst.numel() * dst.element_size()
        for name in self._dirty:
            dst = d.field(name)
            dst.copy_(torch.from_numpy(self._fields[name]))
            self.bytes_h2d += dst.numel() * dst.element_size()
        self._dirty.clear()

    def _pull(self) -> None:
        d = self.dev
        for dst, src in ((self.qpos, d.qpos), (self.qvel, d.qvel), (self.ctrl, d.ctrl)):
            dst.copy_(src)
            self.bytes_d2h += src.numel() * src.element_size()
        self._stale = set(self._out)  # outputs are copied when read

    def step(self, nstep: int = 1, ids=None) -> torch.Tensor:
        """As :meth:`BatchBackend.step`; the diverged mask ``(N,)`` is a CPU bool tensor."""
        a = _ids_np(ids, self.num_envs)
        if a is not None and a.size == 0:
            if int(nstep) < 1:
                raise ValueError(f"HostMirror.step nstep: expected >= 1 substeps, got {nstep}")
            return torch.zeros(self.num_envs, dtype=torch.bool)
        self._push()
        bad = self.dev.step(nstep, None if a is None else torch.from_numpy(a))
        self._pull()
        return bad.cpu()

    def reset(self, ids=None) -> None:
        a = _ids_np(ids, self.num_envs)
        if a is not None and a.size == 0:
            return
        self._push()
        self.dev.reset(None if a is None else torch.from_numpy(a))
        self._pull()

    def forward(self, ids=None) -> None:
        a = _ids_np(ids, self.num_envs)
        if a is not None and a.size == 0:
            return
        self._push()
        self.dev.forward()
        self._pull()

    def read(self, name: str) -> torch.Tensor:
        """The host copy ``(N, ...)`` float64 of output ``name`` (as of the last call)."""
        if name in ("qpos", "qvel", "ctrl"):
            return getattr(self, name)
        if name in self._stale:
            src = self.dev.read(name)
            self._out[name].copy_(src)
            self.bytes_d2h += src.numel() * src.element_size()
            self._stale.discard(name)
        try:
            return self._out[name]
        except KeyError:
            raise ValueError(f"HostMirror.read name: {name!r} was not bound; pass it in outputs= "
                             f"(bound: {sorted(self._out)})") from None

    # ---- model fields ---------------------------------------------------------------------
    def field(self, name: str) -> np.ndarray:
        """The per-world values ``(N, ...)`` float64 of model field ``name``, live on the host
        (written to the device at the next call); :meth:`set_const` after fields it reads."""
        if name not in self._fields:
            self._fields[name] = self.dev.field(name).cpu().numpy().astype(np.float64)
        self._dirty.add(name)  # the caller may write into it
        return self._fields[name]

    expand = field  # the mujoco.batch.Batch spelling

    def set_field(self, name: str, values, ids=None, index=None, set_const: bool = True) -> None:
        """As :meth:`BatchBackend.set_field` (``values`` broadcast to ``field[ids][:, index]``)."""
        arr = self.field(name)
        a = _ids_np(ids, self.num_envs)
        v = values.cpu().numpy() if isinstance(values, torch.Tensor) else np.asarray(values)
        if not np.all(np.isfinite(v)):
            raise ValueError(f"HostMirror.set_field values: expected finite values for {name!r}")
        if a is not None and a.size == 0:
            return
        if index is None:
            arr[slice(None) if a is None else a] = v
        else:
            idx = index if isinstance(index, tuple) else (index,)
            if a is None:
                arr[(slice(None),) + idx] = v
            else:
                sub = arr[a]
                sub[(slice(None),) + idx] = v
                arr[a] = sub
        if set_const and name in _SETCONST_FIELDS:
            self.set_const()

    def set_const(self, ids=None) -> None:
        self._push()
        self.dev.set_const()
        self._pull()

    def get_data(self, i: int):
        """World ``i`` as ``(MjModel, MjData)`` with its per-world fields and state, after
        ``mj_forward`` (for rendering)."""
        import copy

        import mujoco

        if not 0 <= int(i) < self.num_envs:
            raise ValueError(f"HostMirror.get_data i: expected a world in [0, {self.num_envs}), got {i}")
        m = copy.copy(self.model)
        for name in self.dev._fields:
            vals = self._fields[name][i] if name in self._fields else self.dev.field(name)[i].cpu().numpy()
            getattr(m, name)[...] = np.asarray(vals).reshape(getattr(m, name).shape)
        d = mujoco.MjData(m)
        mujoco.mj_setConst(m, d)
        d.qpos[:], d.qvel[:], d.ctrl[:] = self.qpos[i].numpy(), self.qvel[i].numpy(), self.ctrl[i].numpy()
        mujoco.mj_forward(m, d)
        return m, d
