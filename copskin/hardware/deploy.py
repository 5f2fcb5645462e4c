"""The deploy loop: run an exported policy on a hand, at the policy rate, safely
(:func:`run_loop`; the command ``copskin deploy`` is :mod:`copskin.cli.deploy`).

Each control tick (rate from the export's sidecar ``policy.yaml``, 20 Hz for the paper's
tasks):

1. read the hand (joint angles ``q``) and the newest XELA frame (sensor-frame taxel forces
   of every module, calibrated rotations applied by the client);
2. build the actor observation with the training code's own pieces and order —
   ``[q (16) | a_{t−1} (16) | contact encoding]`` (:func:`copskin.tactile.representations.encode`
   of the CoP of the observed modules from :class:`~copskin.tactile.multi.MultiCoPModel`,
   normal-only as in training, after the hardware contact gate of
   :mod:`~copskin.hardware.contact_gate` unless ``contact_gate=False``; ``taxel`` uses the
   sensor-frame taxel forces), stacked over
   ``history`` steps (oldest first) for MLP policies — and check that its layout equals the
   sidecar's name by name before the first step;
3. run the policy (ONNX Runtime or TorchScript; the recurrent state is carried across ticks);
4. apply the training action pipeline (:func:`copskin.tasks.actions.apply_actions`: clip,
   scale, EMA, add, clamp to the limits);
5. pass the target through the :class:`~copskin.hardware.hand.SafetyLayer` (joint limits,
   per-step change limit, torque caps; the watchdog holds position when joint or tactile data
   are older than ``max_age``) and command the hand;
6. optionally record the tick (:class:`~copskin.hardware.recorder.Recorder`, fields
   :func:`record_fields`): the wall-clock
   Unix ``time`` (the schema's meaning of ``time``) and the ``monotonic`` clock of the tick, the XELA frame used (``xela_seq``,
   ``xela_time`` server time, raw ``counts`` in module order, ``temp``), the joints, target,
   action and observation — the one recording schema, so ``copskin emulate --source replay``
   serves a deploy log and its rows line up with the server's clock.

Fail-safe: when the watchdog has held position for more than ``max_holds`` consecutive
ticks (stalled or refused stream, stale joints), the hand is sent its last safe target once
more and the loop stops, saying why (``DeployStats.aborted``).

The loop hands each tick to a :class:`DeployTap` (one assignment) and a viewer reads it in
its own thread at its own rate (``benchmarks/viz_deploy_latency.py`` measures the cost).
:func:`gate_noise` is the contact gate's idle noise from the tare.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import torch

from copskin.tasks.actions import apply_actions

from .policy import ObservationBuilder, Policy, load_sidecar
from .recorder import Field

__all__ = ["Policy", "ObservationBuilder", "DeployStats", "DeployTap", "run_loop", "load_sidecar", "record_fields",
           "gate_noise"]


@dataclass
class DeployStats:
    """What a run did: ticks, holds, achieved rate, and two latencies (s): ``latencies`` from
    the arrival of the frame used to the command (includes the frame's wait for the tick),
    ``compute`` from the tick's reads to the command (observation, CoP, policy, pipeline)."""

    steps: int = 0
    holds: int = 0
    overruns: int = 0
    latencies: list = field(default_factory=list)
    compute: list = field(default_factory=list)
    started: float = 0.0
    ended: float = 0.0
    aborted: str = ""

    def summary(self) -> dict:
        lat = np.array(self.latencies) if self.latencies else np.array([np.nan])
        comp = np.array(self.compute) if self.compute else np.array([np.nan])
        dur = max(self.ended - self.started, 1e-9)
        return {"steps": self.steps, "holds": self.holds, "overruns": self.overruns,
                "rate_hz": self.steps / dur if self.steps else 0.0,
                "latency_median_ms": float(np.nanmedian(lat) * 1e3),
                "latency_p99_ms": float(np.nanpercentile(lat, 99) * 1e3),
                "compute_median_ms": float(np.nanmedian(comp) * 1e3),
                "compute_p99_ms": float(np.nanpercentile(comp, 99) * 1e3)}


class DeployTap:
    """The deploy loop's latest tick, for the viewer: :meth:`put` is one attribute assignment
    of an immutable tuple (no lock, no copy, no wait), :meth:`get` reads it from any thread."""

    def __init__(self):
        self._last = None
        self.ticks = 0

    def put(self, frame, q, q_target, obs, held: bool) -> None:
        """Called by the loop once per tick with the XELA frame used (or None), the joints, the
        commanded target, the observation and whether the watchdog held."""
        self._last = (frame, q, q_target, obs, bool(held), time.monotonic())
        self.ticks += 1

    def get(self):
        return self._last


def run_loop(policy: Policy, sidecar: dict, client, hand, safety, steps: int | None,
             recorder=None, stop=lambda: False, max_holds: int | None = None,
             contact_gate: bool = True, gate_noise: float | None = None, tap=None, clock=time.monotonic,
             sleep=time.sleep, initial_targets=None, cop_method: str | None = None, builder=None,
             cop_normal: str | None = None) -> DeployStats:
    """The control loop of the module docstring for ``steps`` ticks (``None``: until ``stop()``).

    With ``max_holds``, more than that many consecutive held ticks end the loop: the last
    safe target is commanded once more and ``stats.aborted`` says why. ``tap`` (a
    :class:`DeployTap`) receives each tick after the command — the frame
    used, ``q``, the safe target, the observation, whether it held — by one assignment, for
    the viewer to read at its own rate. ``clock`` and ``sleep``
    are the loop's time (default the wall clock; a stepped world such as
    :class:`~copskin.hardware.world.EmulatedWorld` passes its simulated clock and its
    ``sleep``, which advances the world: the loop then runs in lock-step, faster than real
    time). ``initial_targets`` ``(16,)``: the targets the hand's servos hold when the loop
    starts (the first previous target of the pipeline and the safety layer; default the
    measured ``q``). The previous action in the observation is the clipped action
    ``clip(a, −1, 1)``, as in training (the tasks observe ``a.clamp(−1, 1)``). ``cop_method``:
    the taxels → CoP estimator of the observation and ``cop_normal`` the normal its normal-only
    force is projected on (:class:`~.policy.ObservationBuilder`; ``None``: :func:`~.policy.deploy_estimator`);
    ``builder``: an observation builder to use instead (e.g. the emulator world's oracle)."""
    if max_holds is not None and not (isinstance(max_holds, int) and max_holds >= 0):
        raise ValueError(f"max_holds: expected an integer >= 0 or None, got {max_holds!r}")

    if builder is None:
        builder = ObservationBuilder(sidecar, contact_gate=contact_gate, gate_noise=gate_noise, cop_method=cop_method,
                                     cop_normal=cop_normal)
    act = sidecar["action"]
    dt = float(sidecar["control"]["dt_s"])
    lower = torch.tensor(act["joint_lower_rad"], dtype=torch.float64)
    upper = torch.tensor(act["joint_upper_rad"], dtype=torch.float64)
    state = hand.read()
    start = state.q if initial_targets is None else np.asarray(initial_targets, dtype=np.float64)
    targets = torch.as_tensor(safety.reset(start), dtype=torch.float64)
    inc = torch.zeros(16, dtype=torch.float64)
    prev_action = np.zeros(16)
    stats = DeployStats(started=clock())
    next_tick = stats.started
    run_of_holds = 0
    T = getattr(getattr(client, "layout", None), "num_taxels", 368)
    while (steps is None or stats.steps < steps) and not stop():
        now = clock()
        if now < next_tick:
            sleep(next_tick - now)
        elif now - next_tick > dt:
            stats.overruns += 1
            next_tick = now
        next_tick += dt
        t_read = clock()
        state = hand.read()
        frame = client.latest()
        now = clock()
        tactile_age = frame.age(now) if frame is not None else float("inf")
        forces = frame.modules() if frame is not None else {m: np.zeros((n.num_taxels, 3)) for m, n in
                                                            zip(builder.modules, builder.cop.arrays)}
        obs = builder.build(state.q, prev_action, forces)
        a = policy.act(obs)
        new_targets, new_inc = apply_actions(torch.as_tensor(a), targets, inc, lower, upper,
                                             float(act["scale_rad"]), float(act["ema_alpha"]))
        safe, held = safety.filter(new_targets.numpy(), state.q, now - state.time, tactile_age)
        hand.command(safe)
        t_cmd = clock()
        stats.compute.append(t_cmd - t_read)
        if frame is not None:
            stats.latencies.append(t_cmd - frame.arrival)
        targets = torch.as_tensor(safe)
        inc = torch.zeros(16, dtype=torch.float64) if held else new_inc
        prev_action = np.clip(a, -1.0, 1.0)
        stats.holds += int(held)
        stats.steps += 1
        if tap is not None:
            tap.put(frame, state.q, safe, obs, held)
        if recorder is not None:
            recorder.append(time=np.array(time.time()), monotonic=np.array(now), q=state.q, tau=state.tau,
                            q_target=safe, action=a, obs=obs, held=np.array(held), **_frame_row(frame, T))
        run_of_holds = run_of_holds + 1 if held else 0
        if max_holds is not None and run_of_holds > max_holds:
            hand.command(safe)  # the held target again: the hand keeps its position
            stats.aborted = (f"held position for {run_of_holds} consecutive ticks ({run_of_holds * dt:.2f} s): "
                             f"tactile data {tactile_age:.2f} s old, joints {now - state.time:.2f} s old "
                             f"(max age {safety.config.max_age:g} s)")
            break
    stats.ended = clock()
    return stats


def _frame_row(frame, T: int) -> dict:
    """The XELA fields of a recorded tick (zeros and ``xela_seq = −1`` before the first frame)."""
    if frame is None:
        return {"xela_seq": np.array(-1), "xela_time": np.array(0.0), "counts": np.zeros((T, 3), np.uint16),
                "temp": np.zeros(T, np.float32)}
    temp = np.zeros(T, np.float32) if frame.temp is None else frame.temp
    return {"xela_seq": np.array(frame.seq), "xela_time": np.array(frame.time), "counts": frame.counts, "temp": temp}


def record_fields(obs_dim: int, T: int = 368) -> dict:
    """The recording schema of a deploy run (:class:`~copskin.hardware.recorder.Recorder` fields) for an
    observation of ``obs_dim`` and ``T`` taxels: the fields :func:`run_loop` appends each tick."""
    return {"time": Field((), "f8", "s", "", "wall-clock Unix time of the tick"),
            "monotonic": Field((), "f8", "s", "", "time.monotonic() of the tick (the loop's clock)"),
            "xela_seq": Field((), "i8", "", "", "server sequence number of the frame used (-1: none)"),
            "xela_time": Field((), "f8", "s", "", "server Unix time of that frame"),
            "counts": Field((T, 3), "u2", "counts", "taxel", "raw counts of that frame, module order"),
            "temp": Field((T,), "f4", "K", "", "per-taxel temperature of that frame (0: not sent)"),
            "q": Field((16,), "f8", "rad"), "tau": Field((16,), "f8", "N·m"),
            "q_target": Field((16,), "f8", "rad"), "action": Field((16,), "f8"), "obs": Field((obs_dim,), "f4"),
            "held": Field((), "?")}


def gate_noise(client, modules) -> float | None:
    """Per-axis idle noise (N) of ``modules`` from the client's tare: the median over their
    taxel axes of ``std_counts / gain``; None without a tare."""
    if client.tare_noise is None:
        return None
    cal = client.decoder.calibration
    rows = np.concatenate([np.arange(client.layout.num_taxels)[client.layout.slice(m)] for m in modules])
    return float(np.median(client.tare_noise[rows] / cal.gain[rows]))
