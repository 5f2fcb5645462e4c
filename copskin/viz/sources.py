"""Where the viewer's frames come from: a live XELA client, the simulated hand, a recording, or
a running deploy loop. Every source answers :meth:`ViewSource.latest` without blocking (it
reads a latest-frame buffer, never waits for the next frame), so the viewer polls at its own
rate and never slows the loop that fills the buffer.

A :class:`Snapshot` is one frame: ``forces (T, 3)`` N sensor-frame taxel forces in module order
(``T = 368``), ``q (16,)`` rad joint angles or ``None`` (the viewer then keeps the model's
pose), ``q_target (16,)`` rad the commanded targets or ``None``, ``obs`` the policy's
observation or ``None``, ``time`` s on the source's clock, ``seq`` the frame's number.
:meth:`ViewSource.status` is a flat dict for the page: ``rate_hz`` (frames per second of the
stream), ``rejected`` (frames refused), ``age_s`` (how old the newest frame is: staleness),
``stale`` (bool), and source-specific entries.

* :class:`ClientSource` — an :class:`~copskin.hardware.xela.XelaClient`'s ``latest()``;
  joint angles from an optional ``joints()`` callable (the emulated hand's);
* :class:`SimSource` — the emulator's MuJoCo hand read directly (sim CoP → taxel forces,
  :class:`~copskin.hardware.sim.SimForces`), no protocol in between;
* :class:`ReplaySource` — a recording (:func:`load_replay`) under a :class:`~.timeline.Timeline`;
* :class:`TapSource` — a :class:`~copskin.hardware.deploy.DeployTap` the deploy loop writes
  once per tick.
"""

from __future__ import annotations

import abc
import os
import time
from dataclasses import dataclass

import numpy as np

from copskin.calibration.dataset import finger_joints, load_recording
from copskin.io.recording import attr_value, open_read, read_recording
from copskin.robot.hand_data import JOINT_NAMES

from .timeline import Timeline

__all__ = ["Snapshot", "ViewSource", "ClientSource", "SimSource", "ReplayData", "load_replay", "ReplaySource",
           "TapSource"]


@dataclass(frozen=True, eq=False)
class Snapshot:
    """One frame for the viewer (see the module docstring)."""

    forces: np.ndarray
    q: np.ndarray | None = None
    q_target: np.ndarray | None = None
    obs: np.ndarray | None = None
    time: float = 0.0
    seq: int = -1


class ViewSource(abc.ABC):
    """A non-blocking supply of :class:`Snapshot` (module docstring)."""

    label: str = ""

    @abc.abstractmethod
    def latest(self) -> Snapshot | None:
        """The newest frame, or ``None`` before the first; never blocks."""

    def status(self) -> dict:
        return {}

    def close(self) -> None:
        pass


class ClientSource(ViewSource):
    """The latest frame of a started :class:`~copskin.hardware.xela.XelaClient`; ``joints`` an
    optional callable returning ``q (16,)`` (else no joint angles)."""

    def __init__(self, client, joints=None, label: str = ""):
        if not callable(getattr(client, "latest", None)):
            raise ValueError(f"client: expected an XelaClient, got {type(client).__name__}")
        if joints is not None and not callable(joints):
            raise ValueError(f"joints: expected a callable or None, got {type(joints).__name__}")
        self.client, self.joints = client, joints
        self.label = label or client.url

    def latest(self) -> Snapshot | None:
        f = self.client.latest()
        if f is None:
            return None
        q = None if self.joints is None else np.asarray(self.joints(), dtype=np.float64)
        return Snapshot(f.forces, q, time=f.time, seq=f.seq)

    def status(self) -> dict:
        s = self.client.stats()
        age = self.client.age()
        return {"rate_hz": s.rate_hz, "rejected": s.total_rejected, "dropped": s.regressions, "missed": s.missed,
                "age_s": age, "stale": self.client.is_stale(), "connected": s.connected,
                "accepted": s.accepted}


class SimSource(ViewSource):
    """The simulated hand (:class:`~copskin.hardware.sim.HandSimulation`) read directly: each
    :meth:`latest` advances it to the wall clock and returns its joints and the sensor-frame
    taxel forces of its contact sensors (:class:`~copskin.hardware.sim.SimForces`)."""

    label = "simulation"

    def __init__(self, sim, normal_only: bool = False):
        from copskin.hardware.sim import SimForces

        self.sim = sim
        self.forces = SimForces(sim, normal_only=normal_only)
        self._n, self._times = 0, []

    def latest(self) -> Snapshot:
        f = self.forces.forces(self._n, time.time())
        q, _ = self.sim.joints()
        now = time.monotonic()
        self._times = [t for t in self._times if now - t <= 1.0] + [now]
        self._n += 1
        return Snapshot(f, q, time=self.sim.sim_time, seq=self._n)

    def status(self) -> dict:
        t = self._times
        rate = (len(t) - 1) / (t[-1] - t[0]) if len(t) > 1 and t[-1] > t[0] else 0.0
        return {"rate_hz": rate, "rejected": 0, "age_s": 0.0, "stale": False, "sim_time_s": self.sim.sim_time}


# --- recordings ----------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class ReplayData:
    """A recording made ready to show, row-aligned (``N`` rows): ``times (N,)`` s, ``forces
    (N, T, 3)`` float32 N sensor frame, module order; ``q``, ``q_target`` ``(N, 16)`` rad or
    None; ``obs (N, D)`` or None; ``age (N,)`` s the frame's age at the row (deploy logs:
    ``time − xela_time``) or None; ``held (N,)`` bool or None; ``kind`` what it was read as."""

    times: np.ndarray
    forces: np.ndarray
    q: np.ndarray | None = None
    q_target: np.ndarray | None = None
    obs: np.ndarray | None = None
    age: np.ndarray | None = None
    held: np.ndarray | None = None
    kind: str = ""

    def __len__(self) -> int:
        return len(self.times)


def _joint_block(data: dict, name: str, rows: int) -> np.ndarray | None:
    a = data.get(name)
    if a is None:
        return None
    a = np.asarray(a, dtype=np.float64)
    if a.shape != (rows, 16):
        raise ValueError(f"path: dataset {name!r} has shape {a.shape}, expected ({rows}, 16) joints")
    return a


def _calibration_replay(path) -> ReplayData:
    """A single-finger calibration recording: its module's taxel-frame forces turned into the
    sensor frame with the nominal rotations, the finger's 4 joints placed among the 16 (the
    others at the model's default 0)."""
    from copskin.tactile.xela import allegro_right, module_slices

    rec = load_recording(path)
    arrays = allegro_right()
    if rec.module not in arrays:
        raise ValueError(f"path: module {rec.module!r} is not one of the hand's modules")
    R = arrays[rec.module].rotations_np
    T = sum(a.num_taxels for a in arrays.values())
    forces = np.zeros((rec.num_frames, T, 3), np.float32)
    forces[:, module_slices()[rec.module]] = np.einsum("nij,tnj->tni", R, rec.taxel_forces)
    q = np.zeros((rec.num_frames, 16))
    cols = [JOINT_NAMES.index(j) for j in finger_joints(rec.finger)]
    q[:, cols] = rec.q
    return ReplayData(np.asarray(rec.time, np.float64), forces, q, kind=f"calibration ({rec.module})")


def load_replay(path, calibration=None, tare_rows: int = 0) -> ReplayData:
    """Read a recording of the one schema (``docs/recording.md``) for the viewer.

    Forces: ``taxels`` (sensor frame, N) when present; else raw ``counts`` decoded with
    ``calibration`` (an :class:`~copskin.hardware.calibration.XelaCalibration`; nominal when
    None) as ``f_S = R_i · sign · (counts − offset) / gain``, the offset being the mean counts of
    the first ``tare_rows`` rows when ``tare_rows > 0`` (a deploy log starts at rest), else the
    calibration's; else zeros (a sysid recording: joints only). A single-finger calibration
    recording (``copskin.calibration/1``) is read too. ``time`` orders the rows (``monotonic``
    when there is no ``time``)."""
    with open_read(path) as f:
        schema = attr_value(f.attrs.get("schema", ""))
    if schema == "copskin.calibration/1":
        return _calibration_replay(path)
    rec = read_recording(path, schema=None)
    if rec.rows == 0:
        raise ValueError(f"path: {os.fspath(path)} has no complete rows")
    n, d = rec.rows, rec.data
    t = d.get("time", d.get("monotonic"))
    if t is None:
        raise ValueError(f"path: {os.fspath(path)} has no 'time' dataset to play it back by")
    t = np.asarray(t, dtype=np.float64).reshape(n)
    if not (isinstance(tare_rows, int) and 0 <= tare_rows <= n):
        raise ValueError(f"tare_rows: expected an integer in [0, {n}] (the recording's rows), got {tare_rows!r}")
    T = 368
    if "taxels" in d:
        forces = np.asarray(d["taxels"], np.float32)
        kind = "taxels"
    elif "counts" in d:
        from copskin.hardware.calibration import XelaCalibration

        cal = XelaCalibration.nominal_for() if calibration is None else calibration
        counts = np.asarray(d["counts"])
        offset = counts[:tare_rows].astype(np.float64).mean(0) if tare_rows else None
        forces = cal.taxel_to_sensor(cal.counts_to_taxel_forces(counts, offset)).astype(np.float32)
        forces[:, cal.masked] = 0.0
        kind = "counts" + (f", tared over {tare_rows} rows" if tare_rows else "")
    else:
        forces = np.zeros((n, T, 3), np.float32)
        kind = "joints only"
    if forces.shape != (n, T, 3):
        raise ValueError(f"path: taxel data of shape {forces.shape}, expected ({n}, {T}, 3) in module order")
    if attr_value(rec.attrs.get("taxel_order", "modules")) != "modules":
        raise ValueError(f"path: taxels in {rec.attrs.get('taxel_order')!r} order, expected 'modules'")
    age = None
    if "xela_time" in d and "time" in d:
        seq = np.asarray(d.get("xela_seq", np.zeros(n)))
        age = np.where(seq >= 0, t - np.asarray(d["xela_time"], np.float64), np.inf)
    held = np.asarray(d["held"], bool).reshape(n) if "held" in d else None
    obs = np.asarray(d["obs"], np.float64) if "obs" in d else None
    return ReplayData(t, forces, _joint_block(d, "q", n), _joint_block(d, "q_target", n), obs, age, held, kind)


class ReplaySource(ViewSource):
    """A recording played back by a :class:`~.timeline.Timeline` (wall clock ``clock``)."""

    def __init__(self, data: ReplayData, speed: float = 1.0, loop: bool = True, clock=time.monotonic,
                 label: str = ""):
        if not isinstance(data, ReplayData):
            raise ValueError(f"data: expected ReplayData (load_replay), got {type(data).__name__}")
        self.data, self.clock = data, clock
        self.timeline = Timeline(data.times, speed=speed, loop=loop)
        self.label = label or f"replay ({data.kind})"
        self.index = 0

    def at(self, i: int) -> Snapshot:
        d = self.data
        return Snapshot(d.forces[i], None if d.q is None else d.q[i], None if d.q_target is None else d.q_target[i],
                        None if d.obs is None else d.obs[i], float(self.timeline.tau[i]), i)

    def latest(self) -> Snapshot:
        self.index = self.timeline.index(self.clock())
        return self.at(self.index)

    def status(self) -> dict:
        tl, i = self.timeline, self.index
        out = {"rate_hz": 1.0 / tl.dt if tl.dt > 0 else 0.0, "rejected": 0,
               "age_s": float(self.data.age[i]) if self.data.age is not None else 0.0,
               "row": i, "rows": len(tl), "time_s": float(tl.tau[i]), "duration_s": tl.duration,
               "speed": tl.speed, "paused": tl.paused}
        out["stale"] = False  # a recording is never late; the watchdog's holds are shown as they were
        if self.data.held is not None:
            out["held"] = "yes" if self.data.held[i] else "no"
        return out


# --- the deploy loop -----------------------------------------------------------------------
class TapSource(ViewSource):
    """A :class:`~copskin.hardware.deploy.DeployTap`, with the stream's counters from the deploy
    loop's client."""

    label = "deploy"

    def __init__(self, tap: DeployTap, client=None, num_taxels: int = 368):
        self.tap, self.client, self.T = tap, client, num_taxels
        self._zeros = np.zeros((num_taxels, 3))

    def latest(self) -> Snapshot | None:
        last = self.tap.get()
        if last is None:
            return None
        frame, q, q_target, obs, held, _ = last
        forces = self._zeros if frame is None else frame.forces
        return Snapshot(forces, np.asarray(q, np.float64), np.asarray(q_target, np.float64), obs,
                        time=0.0 if frame is None else frame.time, seq=self.tap.ticks)

    def status(self) -> dict:
        out = {"ticks": self.tap.ticks}
        last = self.tap.get()
        out["held"] = bool(last[4]) if last is not None else False
        if self.client is not None:
            s = self.client.stats()
            out.update(rate_hz=s.rate_hz, rejected=s.total_rejected, age_s=self.client.age(),
                       stale=self.client.is_stale())
        return out
