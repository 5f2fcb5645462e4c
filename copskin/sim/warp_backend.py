"""MuJoCo Warp backend: ``num_envs`` worlds of one scene on a GPU (or Warp's CPU device).

:class:`WarpBackend` has the interface of :class:`~copskin.sim.backend.BatchBackend` (step,
reset, forward, read, set_field, set_const) on ``mujoco_warp`` (the optional extra
``copskin[warp]``; imported only here). Differences a caller must know:

* **Device and dtype.** State (``qpos (N, nq)``, ``qvel (N, nv)``, ``ctrl (N, nu)``) and the
  outputs (``sensordata (N, nsensordata)``, ``xpos (N, nbody, 3)``, ``xquat (N, nbody, 4)``
  w-first as in MuJoCo, ...) are **zero-copy** torch views of the Warp arrays
  (``warp.to_torch``), on :attr:`torch_device`
  (``cuda:K`` or ``cpu``), **float32** (MuJoCo Warp computes in single precision). Writing into
  ``qpos``/``qvel``/``ctrl`` writes the worlds' state. Model fields (:meth:`field`) are
  writable torch views too. MuJoCo Warp keeps orientations as quaternions only:
  ``xmat``/``site_xmat``/``geom_xmat (N, n, 9)`` (row-major, as in MjData) are computed from
  ``*xquat`` on the device after every call (a small torch kernel, not a view).
  :class:`~copskin.sim.mirror.HostMirror` gives the CPU float64
  interface the tasks use.
* **Whole-batch kernels.** Every call runs all worlds. ``step(ids=...)`` steps all worlds and
  restores the state of the others (``mjSTATE_INTEGRATION``: positions, velocities, controls,
  warm start, time) afterwards, so they behave as if never stepped; ``forward(ids)``
  recomputes every world (the others' derived fields do not change); ``set_const`` reruns
  MuJoCo Warp's ``set_const`` for every world.
* **Substeps.** On CUDA, ``nstep`` substeps followed by the forward stages are captured once
  per ``nstep`` in a CUDA graph and replayed (a graph is re-captured after a model field is
  expanded, since its arrays change); on the CPU device they run as a plain loop unless
  ``graph=True`` (Warp's CPU graphs replay the recorded launches).
* **Divergence.** A world diverged when, after a step, its ``qpos``/``qvel`` hold a NaN/Inf,
  any ``|qvel| > max_qvel``, MuJoCo Warp flagged a bad ``qacc`` (``OverflowType.BADQACC``) or
  overflowed its contact/constraint capacity (``NEFC``, ``BROADPHASE``, ``NARROWPHASE``:
  physics dropped contacts, so the world's result is wrong; raise ``nconmax``/``njmax``).
  Unlike C MuJoCo, MuJoCo Warp does not reset a bad world itself: the task resets it.
  The mask is a device tensor (no host copy); :attr:`diverged_total` syncs when read.
* **Per-world model fields.** Only fields MuJoCo Warp batches (leading ``*`` in its
  ``types.Model``: masses, inertias, body poses, frictions, actuator gains/biases/force
  ranges, dof damping/armature/friction loss, ``qpos0``, ...) can differ per world; the first
  write expands the field to ``(N, ...)``. Collision filters (``geom_contype``/
  ``geom_conaffinity``, ``body_contype``/``body_conaffinity``) are fixed at
  :func:`mujoco_warp.put_model` and cannot (a scene that needs a geom out of play in some
  worlds moves it out of reach through ``geom_pos``, as the insertion scene does).
* **Static geoms follow per-world poses.** MuJoCo Warp computes ``geom_xpos``/``geom_xquat``
  of geoms on bodies welded to the world only once, in :func:`mujoco_warp.make_data`, from the
  compiled model (its kinematics kernel skips them), so a per-world ``body_pos``/``body_quat``
  of a fixed body (a fixed hand's palm, a hole) or a per-world ``geom_pos``/``geom_quat`` of
  such a geom would move its frame and sites but not its collision geometry. Whenever one of
  those four fields is per world, the backend recomputes those geoms' world poses from the
  model fields (float64 on the device, the chain of fixed bodies from the world) before every
  step and forward pass, as C MuJoCo's ``mj_kinematics`` does every step.

Freshness matches ``BatchBackend``: :meth:`step` ends with a forward pass (``stage`` other
than ``"none"``), so positions, contacts and the netforce contact sensors describe the new
state.
"""

from __future__ import annotations

import dataclasses
from typing import Iterable

import numpy as np
import torch

from ._shared import _SETCONST_FIELDS, STAGES

__all__ = ["WarpBackend", "require_warp", "warp_cuda_available"]

# derived constants that MuJoCo Warp's set_const writes per world (expanded with the inputs)
_DERIVED = ("body_subtreemass", "body_invweight0", "dof_invweight0", "tendon_invweight0", "actuator_acc0",
            "geom_aabb", "geom_rbound")
# the model fields that place a fixed body's geoms (WarpBackend._place_static_geoms)
_STATIC_POSE = ("body_pos", "body_quat", "geom_pos", "geom_quat")
_QUIETED = False
_INSTALL = "pip install 'copskin[warp]' (mujoco-warp, which brings warp-lang)"


def require_warp():
    """``(warp, mujoco_warp)``, or an ImportError in one line saying what to install."""
    try:
        import warp as wp
        import mujoco_warp as mjw
    except ImportError as exc:
        raise ImportError(f"backend 'warp' needs MuJoCo Warp, which is not installed ({exc.name}): {_INSTALL}") from None
    global _QUIETED
    if not _QUIETED:  # Warp's default log level prints a line per kernel module loaded (hundreds)
        wp.config.quiet = True
        if getattr(wp.config, "log_level", None) == getattr(wp, "LOG_INFO", object()):
            wp.config.log_level = wp.LOG_WARNING
        _QUIETED = True
    return wp, mjw


def warp_cuda_available() -> bool:
    """True when mujoco_warp imports and Warp sees a CUDA device (False, never raises, otherwise)."""
    try:
        wp, _ = require_warp()
        wp.config.quiet = True
        wp.init()
        return bool(wp.is_cuda_available())
    except Exception:  # noqa: BLE001 - a missing driver is a plain "no"
        return False


def _resolve_device(wp, device: str | None) -> str:
    wp.config.quiet = True
    wp.init()
    if device is None or device == "cuda":
        if not wp.is_cuda_available():
            raise RuntimeError("backend 'warp': Warp finds no CUDA device (no GPU or no driver); pass device='cpu' "
                               "to run MuJoCo Warp on the CPU (about 100x slower than backend 'batch', for tests)")
        return "cuda:0" if device is None or device == "cuda" else device
    if device != "cpu" and not device.startswith("cuda:"):
        raise ValueError(f"WarpBackend device: expected None, 'cuda', 'cuda:K' or 'cpu', got {device!r}")
    if device.startswith("cuda") and not wp.is_cuda_available():
        raise RuntimeError(f"backend 'warp': device {device!r} requested but Warp finds no CUDA device")
    return device


def _check_torch_cuda(device: str) -> None:
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise RuntimeError(f"backend 'warp': device {device!r} needs a CUDA build of torch (this torch "
                           f"{torch.__version__} has no CUDA); the torch views share Warp's GPU memory")


def _quat_mul(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Hamilton product ``a ⊗ b`` of quaternions ``(..., 4)`` (w, x, y, z, MuJoCo's order)."""
    aw, ax, ay, az = a.unbind(-1)
    bw, bx, by, bz = b.unbind(-1)
    return torch.stack([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                        aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw], -1)


def _quat_rotate(q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """``R(q) v`` for unit quaternions ``q (..., 4)`` (w, x, y, z) and vectors ``v (..., 3)``."""
    w, u = q[..., :1], q[..., 1:]
    t = 2.0 * torch.linalg.cross(u, v)
    return v + w * t + torch.linalg.cross(u, t)


def _ids_mask(ids, n: int, device) -> torch.Tensor | None:
    """``ids`` (indices or bool mask, any device) as a bool mask ``(n,)`` on ``device``."""
    if ids is None:
        return None
    t = torch.as_tensor(ids)
    if t.dtype == torch.bool:
        if t.shape != (n,):
            raise ValueError(f"ids: expected a bool mask of shape ({n},), got {tuple(t.shape)}")
        return t.to(device)
    t = t.reshape(-1).to(torch.long)
    if t.numel() and (int(t.min()) < 0 or int(t.max()) >= n):
        raise ValueError(f"ids: expected simulation indices in [0, {n}), got {int(t.min())}..{int(t.max())}")
    mask = torch.zeros(n, dtype=torch.bool, device=device)
    mask[t.to(device)] = True
    return mask


class WarpBackend:
    """``num_envs`` worlds of ``model`` on MuJoCo Warp (module docstring).

    Args:
        model: the compiled scene (``MjModel``).
        num_envs: number of worlds (>= 1).
        device: ``"cuda"``/``"cuda:K"`` (default: the first GPU; a clear error without one) or
            ``"cpu"`` (Warp's CPU device: correct but slow, for tests).
        outputs: ``Data`` fields to read with :meth:`read` (``sensordata``, ``xpos``, ``xquat``,
            ``xmat``, ``site_xpos``, ``site_xmat``, ``geom_xpos``, ``geom_xmat``, ``cvel``, ...).
        stage: ``"acc"``/``"vel"``/``"pos"`` (a full forward pass after every step: MuJoCo Warp
            has no partial-stage entry point, so all three compute everything) or ``"none"``.
        max_qvel: a world whose ``|qvel|`` exceeds this (rad/s, m/s) counts as diverged.
        nconmax, njmax: contacts and constraint rows allocated per world (MuJoCo Warp's
            defaults when None); an overflow flags the world as diverged.
        graph: capture substeps in a graph and replay it (default: on CUDA; Warp can also
            capture on its CPU device, which the tests use to check the capture logic).
    """

    def __init__(self, model, num_envs: int, device: str | None = None, outputs: Iterable[str] = ("sensordata",),
                 stage: str = "acc", max_qvel: float = 1e3, nconmax: int | None = None, njmax: int | None = None,
                 graph: bool | None = None):
        import mujoco

        wp, mjw = require_warp()
        if int(num_envs) < 1:
            raise ValueError(f"WarpBackend num_envs: expected >= 1 worlds, got {num_envs}")
        if stage not in STAGES:
            raise ValueError(f"WarpBackend stage: expected one of {STAGES}, got {stage!r}")
        if not max_qvel > 0:
            raise ValueError(f"WarpBackend max_qvel: expected a positive speed, got {max_qvel}")
        self.wp, self.mjw = wp, mjw
        self.device = _resolve_device(wp, device)
        _check_torch_cuda(self.device)
        self.torch_device = torch.device(self.device)
        self.model = model
        self.num_envs = int(num_envs)
        self.max_qvel = float(max_qvel)
        self.stage = stage
        self.graph = self.device.startswith("cuda") if graph is None else bool(graph)
        self._stream = (wp.stream_from_torch(torch.cuda.current_stream(self.torch_device))
                        if self.device.startswith("cuda") else None)
        with self._scope():
            self.m = mjw.put_model(model)
            self.d = mjw.make_data(model, nworld=self.num_envs, nconmax=nconmax, njmax=njmax)
            of = mjw.OverflowType
            # BADQACC is reported through the divergence mask, not printed per world
            self.m.opt.warn_overflow = int(self.m.opt.warn_overflow) & ~int(of.BADQACC)
            self._bad_bits = int(of.BADQACC | of.NEFC | of.BROADPHASE | of.NARROWPHASE)
            self._model_specs = {f.name: f.type for f in dataclasses.fields(type(self.m))}
            self.qpos = wp.to_torch(self.d.qpos)
            self.qvel = wp.to_torch(self.d.qvel)
            self.ctrl = wp.to_torch(self.d.ctrl)
            self._overflow = wp.to_torch(self.d.overflow)
            self._out: dict[str, torch.Tensor] = {}
            self._mats: dict[str, torch.Tensor] = {}  # xmat-like outputs: name -> source quaternions
            for name in outputs:
                if name in ("qpos", "qvel", "ctrl"):
                    continue
                arr = getattr(self.d, name, None)
                quat = getattr(self.d, name.replace("xmat", "xquat"), None) if name.endswith("xmat") else None
                if isinstance(arr, wp.array):
                    self._out[name] = self._view(arr)
                elif isinstance(quat, wp.array):  # MuJoCo Warp keeps orientations as quaternions
                    self._mats[name] = self._view(quat)
                    self._out[name] = torch.zeros(self._mats[name].shape[:-1] + (9,), dtype=self.qpos.dtype,
                                                  device=self.torch_device)
                else:
                    raise ValueError(f"WarpBackend outputs: {name!r} is not a MuJoCo Warp Data array")
            self._sig = int(mujoco.mjtState.mjSTATE_INTEGRATION)
            self._state = wp.zeros((self.num_envs, mujoco.mj_stateSize(model, self._sig)), dtype=float)
            self._simple = torch.from_numpy(np.nonzero(np.asarray(model.body_simple) == 2)[0]).to(self.torch_device)
            self._init_static(model)
            self._fields: dict[str, torch.Tensor] = {}
            self._graphs: dict[int, object] = {}
            self._div_total = torch.zeros((), dtype=torch.long, device=self.torch_device)
            self.forward()

    # ------------------------------------------------------------------------------------
    def _init_static(self, model) -> None:
        """The fixed bodies and their geoms, as MuJoCo Warp's ``_geom_local_to_global`` skips
        them: body welded to the world (``body_weldid == 0``) and not under a mocap body."""
        weld, root, mocap = (np.asarray(getattr(model, k)) for k in ("body_weldid", "body_rootid", "body_mocapid"))
        static = (weld == 0) & (mocap[root] == -1)
        # bodies are numbered parents first, so one pass in id order walks every chain down
        self._static_bodies = [int(b) for b in range(1, model.nbody) if static[b]]
        self._parent = [int(p) for p in model.body_parentid]
        sg = np.nonzero(static[np.asarray(model.geom_bodyid)])[0]
        self._static_geoms = torch.from_numpy(sg).to(self.torch_device)
        self._static_geom_body = torch.from_numpy(np.asarray(model.geom_bodyid)[sg].astype(np.int64)).to(
            self.torch_device)
        self._geom_xpos = self.wp.to_torch(self.d.geom_xpos)
        self._geom_xquat = self.wp.to_torch(self.d.geom_xquat)

    def _place_static_geoms(self) -> None:
        """World poses of the fixed bodies' geoms from the per-world model fields (module
        docstring): ``x_b = x_p + R(q_p) body_pos_b``, ``q_b = normalize(q_p ⊗ body_quat_b)`` down
        the chain from the world, then ``geom_xpos = x_b + R(q_b) geom_pos``, ``geom_xquat =
        q_b ⊗ geom_quat``. Nothing to do until one of those fields has been handed out for
        writing (:meth:`field`): make_data's poses are the compiled model's."""
        if not len(self._static_geoms) or not any(k in self._fields for k in _STATIC_POSE):
            return
        n, f64 = self.num_envs, torch.float64
        bp, bq, gp, gq = (self.wp.to_torch(getattr(self.m, k)).to(f64).expand(n, -1, -1) for k in _STATIC_POSE)
        xpos = torch.zeros((n, bp.shape[1], 3), dtype=f64, device=self.torch_device)
        xquat = torch.zeros((n, bp.shape[1], 4), dtype=f64, device=self.torch_device)
        xquat[..., 0] = 1.0
        for b in self._static_bodies:
            p = self._parent[b]
            xpos[:, b] = xpos[:, p] + _quat_rotate(xquat[:, p], bp[:, b])
            q = _quat_mul(xquat[:, p], bq[:, b])
            xquat[:, b] = q / q.norm(dim=-1, keepdim=True)
        g, gb = self._static_geoms, self._static_geom_body
        self._geom_xpos[:, g] = (xpos[:, gb] + _quat_rotate(xquat[:, gb], gp[:, g])).to(self._geom_xpos.dtype)
        self._geom_xquat[:, g] = _quat_mul(xquat[:, gb], gq[:, g]).to(self._geom_xquat.dtype)

    def _scope(self):
        import contextlib

        stack = contextlib.ExitStack()
        stack.enter_context(self.wp.ScopedDevice(self.device))
        if self._stream is not None:  # warp launches on torch's current stream: no cross-stream races
            stack.enter_context(self.wp.ScopedStream(self._stream))
        return stack

    def _view(self, arr) -> torch.Tensor:
        t = self.wp.to_torch(arr)
        if t.ndim >= 4 and t.shape[-2:] == (3, 3):  # mat33 → 9 row-major numbers, as MjData
            t = t.view(*t.shape[:-2], 9)
        return t

    def _refresh_mats(self) -> None:
        """``*_xmat (N, n, 9)`` (row-major) from the unit quaternions ``*_xquat`` (w, x, y, z)."""
        for name, q in self._mats.items():
            w, x, y, z = q.unbind(-1)
            self._out[name].copy_(torch.stack([
                1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
                2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
                2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1))

    def _body(self, nstep: int) -> None:
        for _ in range(nstep):
            self.mjw.step(self.m, self.d)
        if self.stage != "none":
            self.mjw.forward(self.m, self.d)

    def _run(self, nstep: int) -> None:
        """``nstep`` substeps + the forward stages for every world (graph replay on CUDA)."""
        if not self.graph:
            self._body(nstep)
            return
        g = self._graphs.get(nstep)
        if g is None:
            # load every kernel outside the capture: run the body once, then put the state back
            self.mjw.get_state(self.m, self.d, self._state, self._sig)
            self._body(nstep)
            self.mjw.set_state(self.m, self.d, self._state, self._sig)
            self.mjw.forward(self.m, self.d)
            with self.wp.ScopedCapture(device=self.device, stream=self._stream) as cap:
                self._body(nstep)
            g = self._graphs[nstep] = cap.graph
        self.wp.capture_launch(g, stream=self._stream)

    @property
    def diverged_total(self) -> int:
        """Worlds flagged diverged so far (reading it waits for the device)."""
        return int(self._div_total)

    def step(self, nstep: int = 1, ids=None) -> torch.Tensor:
        """Advance worlds ``ids`` (all if None) by ``nstep`` substeps (controls held), then the
        forward stages. Returns the diverged mask ``(N,)`` bool on :attr:`torch_device`
        (module docstring); worlds not stepped are never flagged."""
        if int(nstep) < 1:
            raise ValueError(f"WarpBackend.step nstep: expected >= 1 substeps, got {nstep}")
        sel = _ids_mask(ids, self.num_envs, self.torch_device)
        if sel is not None and not bool(sel.any()):
            return torch.zeros(self.num_envs, dtype=torch.bool, device=self.torch_device)
        with self._scope():
            self._place_static_geoms()
            self._overflow.zero_()
            if sel is not None:
                keep = self.wp.from_torch(~sel)
                self.mjw.get_state(self.m, self.d, self._state, self._sig, active=keep)
            self._run(int(nstep))
            if sel is not None:  # the others go back to where they were
                self.mjw.set_state(self.m, self.d, self._state, self._sig, active=keep)
                if self.stage != "none":
                    self.mjw.forward(self.m, self.d)
        self._refresh_mats()
        qv = self.qvel
        bad = (self._overflow & self._bad_bits) != 0
        bad |= ~torch.isfinite(self.qpos).all(-1) | ~torch.isfinite(qv).all(-1)
        bad |= (qv.abs() > self.max_qvel).any(-1)  # NaN compares False: caught above
        if sel is not None:
            bad &= sel
        self._div_total += bad.sum()
        return bad

    def reset(self, ids=None) -> None:
        """Reset worlds ``ids`` (indices or bool mask; all if None) to the model's defaults
        (``qpos0``, zero velocity and controls), without a forward pass (as ``BatchBackend``)."""
        sel = _ids_mask(ids, self.num_envs, self.torch_device)
        if sel is not None and not bool(sel.any()):
            return
        with self._scope():
            self.mjw.reset_data(self.m, self.d, reset=None if sel is None else self.wp.from_torch(sel))
        self._refresh_mats()

    def forward(self, ids=None) -> None:
        """Forward pass: derived fields and sensors describe the current state. Runs every world
        (``ids`` is accepted for the interface; the others' outputs are unchanged)."""
        if ids is not None and not bool(_ids_mask(ids, self.num_envs, self.torch_device).any()):
            return
        with self._scope():
            self._place_static_geoms()
            self.mjw.forward(self.m, self.d)
        self._refresh_mats()

    def read(self, name: str) -> torch.Tensor:
        """The live view ``(N, ...)`` float32 of output ``name`` (named in ``outputs``)."""
        if name in ("qpos", "qvel", "ctrl"):
            return getattr(self, name)
        try:
            return self._out[name]
        except KeyError:
            raise ValueError(f"WarpBackend.read name: {name!r} was not bound; pass it in outputs= "
                             f"(bound: {sorted(self._out)})") from None

    # ---- per-world model fields ----------------------------------------------------------
    def _batched(self, name: str) -> bool:
        spec = self._model_specs.get(name)
        return bool(getattr(spec, "shape", ())) and spec.shape[0] == "*"

    def _expand(self, name: str) -> None:
        arr = getattr(self.m, name)
        if arr.shape[0] == self.num_envs:
            return
        host = arr.numpy()
        tiled = np.broadcast_to(host[:1], (self.num_envs,) + host.shape[1:]).copy()
        with self._scope():
            setattr(self.m, name, self.wp.array(tiled, dtype=arr.dtype, device=self.device))
        self._graphs.clear()  # captured graphs hold the old arrays

    def field(self, name: str) -> torch.Tensor:
        """The per-world values ``(N, ...)`` of model field ``name`` (expanded on first use), as a
        live, writable float32 torch view on :attr:`torch_device`; call :meth:`set_const` after
        writing a field that ``set_const`` reads."""
        if name in self._fields:
            return self._fields[name]
        if not self._batched(name):
            raise ValueError(f"WarpBackend.field name: {name!r} is not a per-world model field in MuJoCo Warp "
                             f"(only fields whose types.Model spec starts with '*' can differ per world)")
        self._expand(name)
        if name in _SETCONST_FIELDS:  # the constants set_const derives from it must be per world too
            for d in _DERIVED:
                if self._batched(d) and getattr(self.m, d).shape[0] not in (0, self.num_envs):
                    self._expand(d)
        self._fields[name] = self._view(getattr(self.m, name))
        return self._fields[name]

    def set_field(self, name: str, values, ids=None, index=None, set_const: bool = True) -> None:
        """Write per-world values into model field ``name``: ``values`` broadcast to
        ``field[ids][:, index]`` (as :meth:`BatchBackend.set_field`); constants follow when the
        field feeds them."""
        t = self.field(name)
        v = torch.as_tensor(values, dtype=t.dtype, device=t.device)
        if not bool(torch.isfinite(v).all()):
            raise ValueError(f"WarpBackend.set_field values: expected finite values for {name!r}")
        if ids is None:
            rows = None
        else:
            rows = _ids_mask(ids, self.num_envs, self.torch_device).nonzero().flatten()
            if rows.numel() == 0:
                return
        idx = () if index is None else (index if isinstance(index, tuple) else (index,))
        idx = tuple(torch.as_tensor(i, device=t.device) if isinstance(i, (np.ndarray, list, torch.Tensor)) else i
                    for i in idx)
        if rows is None:
            t[(slice(None),) + idx] = v
        else:
            sub = t[rows]
            sub[(slice(None),) + idx] = v
            t[rows] = sub
        if set_const and name in _SETCONST_FIELDS:
            self.set_const()

    def set_const(self, ids=None) -> None:
        """MuJoCo Warp's ``set_const`` (derived constants from masses, inertias, armature, body
        poses) for every world; the state is kept."""
        with self._scope():
            self.mjw.set_const(self.m, self.d)
            self._simple_invweight()
        self._refresh_mats()

    def _simple_invweight(self) -> None:
        """mj_setConst's special case that MuJoCo Warp 4.1's ``set_const`` lacks: a body moved
        only by slide joints (``body_simple == 2``) has ``body_invweight0 = (1/m, 0)``, not the
        mean of the three translational diagonal entries of ``J M⁻¹ Jᵀ`` (a third of that for one
        slide). The contact softness of such bodies depends on it."""
        if not len(self._simple):
            return
        inv = self.wp.to_torch(self.m.body_invweight0)
        mass = self.wp.to_torch(self.m.body_mass)[:, self._simple]
        inv[:, self._simple, 0] = 1.0 / mass.clamp_min(1e-15).expand(inv.shape[0], -1)
        inv[:, self._simple, 1] = 0.0
