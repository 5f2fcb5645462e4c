"""Physics backends: many simulations of one scene behind a narrow interface.

A task talks to physics only through :class:`Backend` (step, reset, read, write fields), so a
GPU backend (MuJoCo Warp) can replace :class:`BatchBackend` without touching the tasks.

:class:`BatchBackend` runs ``num_envs`` simulations of one ``MjModel`` on a
``mujoco.batch.Batch`` thread pool. State and inputs (``qpos (N, nq)``, ``qvel (N, nv)``,
``ctrl (N, nu)``) are live torch views of the batch's own arrays (``torch.from_numpy``, no
copy): writing into them writes the simulations' state. Output fields (``sensordata``,
``xpos``, ``site_xmat``, ...) are read-only torch views refreshed by every call; they must be
named at construction (``outputs=``), because a batch copies out only fields bound before a
call.

Freshness. As with ``mj_step``, derived fields after a plain step describe the state before
the last substep. :meth:`BatchBackend.step` therefore ends with the forward stages
(``stage="acc"`` by default: positions, velocities and the contact forces the contact sensors
read all describe the new state; about one extra ``mj_forward`` per call).

Divergence. A simulation diverged when, after a step, its ``qpos``/``qvel`` hold a NaN/Inf,
any ``|qvel|`` exceeds ``max_qvel``, MuJoCo's warning counters for bad ``qpos``/``qvel``/
``qacc`` rose (MuJoCo then resets that simulation itself), or MuJoCo raised in it
(``mujoco.batch.SimulationError``). :meth:`step` never raises for these: it returns the
boolean mask ``(N,)``; the task resets those simulations and counts them
(:attr:`BatchBackend.diverged_total`).

Per-simulation model fields (domain randomization): :meth:`set_field` writes
``(N, ...)``-broadcastable values (or rows ``ids``) into an expanded model field
(``geom_friction``, ``body_mass``, ``actuator_gainprm``, ...) and reruns ``mj_setConst`` when
the field feeds derived constants (masses, inertias, armature).
"""

from __future__ import annotations

import warnings
from typing import Iterable, Protocol, Sequence

import numpy as np
import torch

from ._shared import _SETCONST_FIELDS, STAGES, _ids_np
from .mirror import HostMirror
from .warp_backend import WarpBackend

__all__ = ["Backend", "BatchBackend", "STAGES", "BACKENDS", "make_backend"]

#: backend names for :func:`make_backend` (``tasks.make(..., backend=...)``)
BACKENDS = ("batch", "warp")


class Backend(Protocol):
    """What a task needs from physics. Tensors are ``(num_envs, ...)``, float64, CPU for
    :class:`BatchBackend` (a GPU backend keeps them on its device)."""

    model: object  # the MjModel the scene compiled to (names, sizes, defaults)
    num_envs: int
    qpos: torch.Tensor
    qvel: torch.Tensor
    ctrl: torch.Tensor

    def step(self, nstep: int, ids: torch.Tensor | None = None) -> torch.Tensor: ...  # -> diverged mask (N,)

    def reset(self, ids: torch.Tensor | None = None) -> None: ...  # to the model's defaults, no forward

    def forward(self, ids: torch.Tensor | None = None) -> None: ...

    def read(self, name: str) -> torch.Tensor: ...

    def set_field(self, name: str, values, ids: torch.Tensor | None = None, index=None,
                  set_const: bool = True) -> None: ...

    def set_const(self, ids: torch.Tensor | None = None) -> None: ...


class BatchBackend:
    """``num_envs`` simulations of ``model`` on ``mujoco.batch`` (CPU threads).

    Args:
        model: the compiled scene (``MjModel``).
        num_envs: number of simulations (>= 1).
        nthread: MuJoCo worker threads (>= 1).
        outputs: output fields to read later with :meth:`read` (``sensordata``, ``xpos``,
            ``xquat``, ``xmat``, ``site_xpos``, ``site_xmat``, ``cvel``, ...).
        stage: forward stages computed at the new state after every :meth:`step`:
            ``"acc"`` (default: sensors current), ``"vel"``, ``"pos"`` or ``"none"``.
        max_qvel: a simulation whose ``|qvel|`` exceeds this (rad/s or m/s) counts as diverged.
    """

    def __init__(self, model, num_envs: int, nthread: int = 1, outputs: Iterable[str] = ("sensordata",),
                 stage: str = "acc", max_qvel: float = 1e3):
        import mujoco
        import mujoco.batch as mb

        if int(num_envs) < 1:
            raise ValueError(f"BatchBackend num_envs: expected >= 1 simulations, got {num_envs}")
        if int(nthread) < 1:
            raise ValueError(f"BatchBackend nthread: expected >= 1 threads, got {nthread}")
        if stage not in STAGES:
            raise ValueError(f"BatchBackend stage: expected one of {STAGES}, got {stage!r}")
        if not max_qvel > 0:
            raise ValueError(f"BatchBackend max_qvel: expected a positive speed, got {max_qvel}")
        self.model = model
        self.num_envs = int(num_envs)
        self.nthread = int(nthread)
        self.max_qvel = float(max_qvel)
        self._stage = {"none": mujoco.mjtStage.mjSTAGE_NONE, "pos": mujoco.mjtStage.mjSTAGE_POS,
                       "vel": mujoco.mjtStage.mjSTAGE_VEL, "acc": mujoco.mjtStage.mjSTAGE_ACC}[stage]
        self._acc = mujoco.mjtStage.mjSTAGE_ACC
        self._none = mujoco.mjtStage.mjSTAGE_NONE
        self._SimulationError = mb.SimulationError
        self.batch = mb.Batch(model, self.num_envs, self.nthread)
        b = self.batch
        # bind everything before the first call (a field bound later reads zeros)
        self._np = {name: b.bind(name) for name in ("qpos", "qvel", "ctrl")}
        self._out: dict[str, torch.Tensor] = {}
        for name in outputs:
            if name in self._np:
                continue
            try:
                arr = b.bind(name)
            except ValueError as exc:
                raise ValueError(f"BatchBackend outputs: {name!r} is not an MjData field ({exc})") from None
            with warnings.catch_warnings():  # read-only outputs: torch warns about non-writable arrays
                warnings.simplefilter("ignore", UserWarning)
                self._out[name] = torch.from_numpy(arr)
        self.qpos = torch.from_numpy(self._np["qpos"])
        self.qvel = torch.from_numpy(self._np["qvel"])
        self.ctrl = torch.from_numpy(self._np["ctrl"])
        self._bad_warn = np.array([int(mujoco.mjtWarning.mjWARN_BADQPOS), int(mujoco.mjtWarning.mjWARN_BADQVEL),
                                   int(mujoco.mjtWarning.mjWARN_BADQACC)])
        self.diverged_total = 0
        self.batch.forward()

    # ------------------------------------------------------------------------------------
    def _warn_counts(self) -> np.ndarray:
        return self.batch.warning[:, self._bad_warn, 1].sum(-1).astype(np.int64)

    def step(self, nstep: int = 1, ids=None) -> torch.Tensor:
        """Advance simulations ``ids`` (all if None) by ``nstep`` substeps (controls held), then
        compute the configured stages. Returns the diverged mask ``(N,)`` (module docstring);
        simulations not stepped are never flagged."""
        if int(nstep) < 1:
            raise ValueError(f"BatchBackend.step nstep: expected >= 1 substeps, got {nstep}")
        a = _ids_np(ids, self.num_envs)
        if a is not None and a.size == 0:
            return torch.zeros(self.num_envs, dtype=torch.bool)
        before = self._warn_counts()
        failed = np.zeros(self.num_envs, dtype=bool)
        try:
            self.batch.step(a, nstep=int(nstep), stage=self._stage)
        except self._SimulationError as exc:
            failed[np.asarray(exc.ids, dtype=np.int64)] = True
        bad = failed | (self._warn_counts() > before)
        if a is not None:
            sel = np.zeros(self.num_envs, dtype=bool)
            sel[a] = True
        qv = self._np["qvel"]
        bad |= ~np.isfinite(self._np["qpos"]).all(-1) | ~np.isfinite(qv).all(-1)
        with np.errstate(invalid="ignore"):
            bad |= (np.abs(qv) > self.max_qvel).any(-1)
        if a is not None:
            bad &= sel
        n = int(bad.sum())
        self.diverged_total += n
        return torch.from_numpy(bad)

    def reset(self, ids=None) -> None:
        """Reset simulations ``ids`` (indices or a bool mask; all if None) to the model's
        defaults (``qpos0``, zero velocity, controls 0) *without* a forward pass: write the
        new state into :attr:`qpos` / :attr:`qvel` / :attr:`ctrl`, then call :meth:`forward`."""
        a = _ids_np(ids, self.num_envs)
        if a is not None and a.size == 0:
            return
        self.batch.reset(a, stage=self._none)

    def forward(self, ids=None) -> None:
        """``mj_forward`` for simulations ``ids`` (all if None): derived fields and sensors
        describe their current state."""
        a = _ids_np(ids, self.num_envs)
        if a is not None and a.size == 0:
            return
        self.batch.forward(a, stage=self._acc)

    def read(self, name: str) -> torch.Tensor:
        """The live, read-only view ``(N, ...)`` of output field ``name`` (named in ``outputs``);
        ``qpos``/``qvel``/``ctrl`` are writable views."""
        if name in self._np:
            return getattr(self, name)
        try:
            return self._out[name]
        except KeyError:
            raise ValueError(f"BatchBackend.read name: {name!r} was not bound; pass it in outputs= "
                             f"(bound: {sorted(self._out)})") from None

    def field(self, name: str) -> np.ndarray:
        """The per-simulation values ``(N, ...)`` of model field ``name`` (expanded on first use),
        live: write into it, then call :meth:`set_const` if ``mj_setConst`` reads the field."""
        try:
            return self.batch.expand(name)
        except (ValueError, KeyError, AttributeError) as exc:
            raise ValueError(f"BatchBackend.field name: {name!r} is not a per-simulation model field "
                             f"({exc})") from None

    def set_field(self, name: str, values, ids=None, index=None, set_const: bool = True) -> None:
        """Write per-simulation values into model field ``name``.

        ``values`` broadcast to ``field[ids][:, index]`` (``ids``: simulations, all if None;
        ``index``: a position/slice/index array into the field's per-simulation part, e.g.
        a geom id and column ``(gid, 0)``). Constants follow (``mj_setConst``) when needed."""
        arr = self.field(name)
        a = _ids_np(ids, self.num_envs)
        v = values.cpu().numpy() if isinstance(values, torch.Tensor) else np.asarray(values)
        if not np.all(np.isfinite(v)):
            raise ValueError(f"BatchBackend.set_field values: expected finite values for {name!r}")
        rows = slice(None) if a is None else a
        if a is not None and a.size == 0:
            return
        if index is None:
            arr[rows] = v
        else:
            idx = index if isinstance(index, tuple) else (index,)
            if a is None:
                arr[(slice(None),) + idx] = v
            else:
                sub = arr[a]
                sub[(slice(None),) + idx] = v
                arr[a] = sub
        if set_const and name in _SETCONST_FIELDS:
            self.set_const(a)

    def set_const(self, ids=None) -> None:
        """Rerun ``mj_setConst`` (derived constants from masses, inertias, armature)."""
        a = _ids_np(ids, self.num_envs)
        self.batch.set_const(a)

    def get_data(self, i: int):
        """Simulation ``i`` as an ``MjData`` with current derived fields (for rendering), and
        its model: ``(model_i, data_i)``."""
        import mujoco

        if not 0 <= int(i) < self.num_envs:
            raise ValueError(f"BatchBackend.get_data i: expected a simulation in [0, {self.num_envs}), got {i}")
        m = self.batch.get_model(int(i))
        d = self.batch.get_data(int(i))
        mujoco.mj_forward(m, d)
        return m, d


def make_backend(kind: str, model, num_envs: int, *, nthread: int = 1, outputs: Sequence[str] = ("sensordata",),
                 max_qvel: float = 1e3, device: str | None = None, nconmax: int | None = None,
                 njmax: int | None = None):
    """The backend a task talks to: ``"batch"`` → :class:`BatchBackend` (``nthread`` CPU threads);
    ``"warp"`` → :class:`~copskin.sim.warp_backend.WarpBackend` on ``device`` (default the first
    CUDA GPU) seen through :class:`~copskin.sim.mirror.HostMirror` (CPU float64 tensors, the
    interface of :class:`BatchBackend`), with ``nconmax``/``njmax`` per world (None: MuJoCo
    Warp's guess). Raises a one-line ImportError/RuntimeError when MuJoCo Warp or a CUDA device
    is missing."""
    if kind == "batch":
        return BatchBackend(model, num_envs, nthread, outputs=outputs, max_qvel=max_qvel)
    if kind == "warp":
        dev = WarpBackend(model, num_envs, device=device, outputs=outputs, max_qvel=max_qvel, nconmax=nconmax,
                          njmax=njmax)
        return HostMirror(dev, outputs)
    raise ValueError(f"backend: expected one of {BACKENDS}, got {kind!r}")
