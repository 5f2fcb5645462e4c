"""``copskin deploy``: run an exported policy on a hand, at the policy rate, safely.

Each control tick (rate from the export's sidecar ``policy.yaml``, 20 Hz for the paper's
tasks):

1. read the hand (joint angles ``q``) and the newest XELA frame (sensor-frame taxel forces
   of every module, calibrated rotations applied by the client);
2. build the actor observation with the training code's own pieces and order —
   ``[q (16) | a_{t−1} (16) | contact encoding]`` (:func:`copskin.tactile.representations.encode`
   of the CoP of the observed modules from :class:`~copskin.tactile.multi.MultiCoPModel`,
   normal-only as in training; ``taxel`` uses the sensor-frame taxel forces), stacked over
   ``history`` steps (oldest first) for MLP policies — and check that its layout equals the
   sidecar's name by name before the first step;
3. run the policy (ONNX Runtime or TorchScript; the recurrent state is carried across ticks);
4. apply the training action pipeline (:func:`copskin.tasks.actions.apply_actions`: clip,
   scale, EMA, add, clamp to the limits);
5. pass the target through the :class:`~copskin.hardware.hand.SafetyLayer` (joint limits,
   per-step change limit, torque caps; the watchdog holds position when joint or tactile data
   are older than ``max_age``) and command the hand;
6. optionally record the tick (:class:`~copskin.hardware.recorder.Recorder`).

Ctrl-C stops cleanly: the hand keeps its last safe target, the client and the recorder close.
``--hand emulator`` runs one MuJoCo simulation in this process that serves both the XELA
stream (a WebSocket server on loopback, through the skin response model) and the hand, with a
probe pressing a fingertip, so touch follows the policy's motion.
"""

from __future__ import annotations

import argparse
import collections
import logging
import signal
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

__all__ = ["Policy", "ObservationBuilder", "DeployStats", "run_loop", "load_sidecar", "add_arguments", "run"]

log = logging.getLogger(__name__)


def load_sidecar(policy_path: str | Path, sidecar: str | Path | None = None) -> dict:
    """The export's ``policy.yaml`` (next to the policy unless given)."""
    path = Path(sidecar) if sidecar is not None else Path(policy_path).with_name("policy.yaml")
    if not path.exists():
        raise ValueError(f"sidecar: {path} not found; deploy needs the policy.yaml written by `copskin export`")
    try:
        return _read_sidecar(path)
    except ValueError as e:
        raise ValueError(f"sidecar {path}: {e}") from None


def _read_sidecar(path: Path) -> dict:
    import yaml

    try:
        side = yaml.safe_load(path.read_text())
    except yaml.YAMLError as e:
        raise ValueError(f"not valid YAML ({e})") from None
    if not isinstance(side, dict):
        raise ValueError("expected a YAML mapping, the policy.yaml written by `copskin export`")
    for key in ("observation", "control", "action", "representation"):
        if key not in side:
            raise ValueError(f"missing '{key}'")
    return side


class Policy:
    """An exported policy: ``.onnx`` through ONNX Runtime or ``.pt`` TorchScript.

    ``act(obs (D,)) → actions (A,)``; the GRU hidden state is kept between calls and zeroed
    by :meth:`reset`."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        if not self.path.exists():
            raise ValueError(f"policy: {self.path} not found")
        if self.path.suffix == ".onnx":
            import onnxruntime as ort

            self.session = ort.InferenceSession(str(self.path), providers=["CPUExecutionProvider"])
            inputs = {i.name: i for i in self.session.get_inputs()}
            self.obs_name = next(n for n in inputs if n.startswith("obs"))
            self.h_name = next((n for n in inputs if n.startswith("h")), None)
            self.h_shape = None if self.h_name is None else [int(d) for d in inputs[self.h_name].shape]
            self.kind = "onnx"
        elif self.path.suffix == ".pt":
            self.module = torch.jit.load(str(self.path))
            self.kind = "jit"
        else:
            raise ValueError(f"policy: expected a .onnx or .pt file, got {self.path.name}")
        self.reset()

    def reset(self) -> None:
        if self.kind == "onnx":
            self.h = None if self.h_name is None else np.zeros(self.h_shape, np.float32)
        elif hasattr(self.module, "reset"):
            self.module.reset()

    def act(self, obs: np.ndarray) -> np.ndarray:
        x = np.asarray(obs, np.float32)[None]
        if self.kind == "onnx":
            feed = {self.obs_name: x}
            if self.h is not None:
                feed[self.h_name] = self.h
            out = self.session.run(None, feed)
            if self.h is not None:
                self.h = out[1]
            return np.asarray(out[0][0], np.float64)
        with torch.inference_mode():
            return self.module(torch.from_numpy(x))[0].double().numpy()


class ObservationBuilder:
    """The actor observation of the sidecar's task and representation, from hardware signals."""

    def __init__(self, sidecar: dict):
        from copskin.robot.hand_data import JOINT_NAMES
        from copskin.tactile.multi import MultiCoPModel
        from copskin.tactile.representations import layout
        from copskin.tactile.xela import allegro_right

        obs = sidecar["observation"]
        self.rep = sidecar["representation"]
        self.modules = tuple(obs["modules"])
        self.normal_only = bool(obs.get("normal_only", True))
        self.history = max(1, int(sidecar.get("history") or 1))
        arrays = allegro_right()
        unknown = [m for m in self.modules if m not in arrays]
        if unknown:
            raise ValueError(f"sidecar observation.modules: unknown modules {unknown}")
        counts = [arrays[m].num_taxels for m in self.modules]
        self.cop = MultiCoPModel([arrays[m] for m in self.modules], normal_only=False)
        single = ([f"q/{j}" for j in JOINT_NAMES] + [f"prev_action/{j}" for j in JOINT_NAMES]
                  + layout(self.rep, self.modules, counts))
        # training stacks observations exactly when an MLP runs on history > 1 (copskin.rl.runner)
        stacked = sidecar.get("arch") == "mlp" and self.history > 1
        if not stacked:
            self.history = 1
        self.layout = [f"t-{self.history - 1 - k}/{n}" for k in range(self.history) for n in single] \
            if stacked else single
        expected = list(obs["layout"])
        if self.layout != expected:
            n = max(len(self.layout), len(expected))
            pad = lambda names: names + [None] * (n - len(names))  # noqa: E731
            diff = next(i for i, (a, b) in enumerate(zip(pad(self.layout), pad(expected))) if a != b)
            raise ValueError(f"sidecar observation.layout: entry {diff} is {pad(expected)[diff]!r}, this build "
                             f"makes {pad(self.layout)[diff]!r}; the export does not match the training code "
                             "of this copskin")
        self._past: collections.deque = collections.deque(maxlen=self.history)

    @property
    def dim(self) -> int:
        return len(self.layout)

    def reset(self) -> None:
        self._past.clear()

    def contact(self, module_forces: dict[str, np.ndarray]) -> np.ndarray:
        """The contact encoding from sensor-frame taxel forces ``{module: (N, 3)}``."""
        from copskin.tactile.cop import CoPResult
        from copskin.tactile.representations import encode

        taxels = [torch.as_tensor(np.asarray(module_forces[m], np.float64)) for m in self.modules]
        if self.rep == "base":
            return np.zeros(0)
        if self.rep == "taxel":
            return encode("taxel", taxel_forces=taxels).numpy()
        with torch.no_grad():
            cop = self.cop.taxels_to_cop(taxels)
        force = cop.normal_force() if self.normal_only else cop.force
        on = cop.active.unsqueeze(-1)
        res = CoPResult(force=torch.where(on, force, 0.0), point=torch.where(on, cop.point, 0.0),
                        normal=torch.zeros_like(force), active=cop.active)
        return encode(self.rep, res).numpy()

    def build(self, q: np.ndarray, prev_action: np.ndarray, module_forces: dict[str, np.ndarray]) -> np.ndarray:
        single = np.concatenate([np.asarray(q, np.float64), np.asarray(prev_action, np.float64),
                                 self.contact(module_forces)])
        if not self._past:
            self._past.extend([single] * self.history)
        else:
            self._past.append(single)
        return np.concatenate(list(self._past)).astype(np.float32)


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


def run_loop(policy: Policy, sidecar: dict, client, hand, safety, steps: int | None,
             recorder=None, stop=lambda: False) -> DeployStats:
    """The control loop of the module docstring for ``steps`` ticks (``None``: until ``stop()``)."""
    from copskin.tasks.actions import apply_actions

    builder = ObservationBuilder(sidecar)
    act = sidecar["action"]
    dt = float(sidecar["control"]["dt_s"])
    lower = torch.tensor(act["joint_lower_rad"], dtype=torch.float64)
    upper = torch.tensor(act["joint_upper_rad"], dtype=torch.float64)
    state = hand.read()
    targets = torch.as_tensor(safety.reset(state.q), dtype=torch.float64)
    inc = torch.zeros(16, dtype=torch.float64)
    prev_action = np.zeros(16)
    stats = DeployStats(started=time.monotonic())
    next_tick = stats.started
    while (steps is None or stats.steps < steps) and not stop():
        now = time.monotonic()
        if now < next_tick:
            time.sleep(next_tick - now)
        elif now - next_tick > dt:
            stats.overruns += 1
            next_tick = now
        next_tick += dt
        t_read = time.monotonic()
        state = hand.read()
        frame = client.latest()
        now = time.monotonic()
        tactile_age = frame.age(now) if frame is not None else float("inf")
        forces = frame.modules() if frame is not None else {m: np.zeros((n.num_taxels, 3)) for m, n in
                                                            zip(builder.modules, builder.cop.arrays)}
        obs = builder.build(state.q, prev_action, forces)
        a = policy.act(obs)
        new_targets, new_inc = apply_actions(torch.as_tensor(a), targets, inc, lower, upper,
                                             float(act["scale_rad"]), float(act["ema_alpha"]))
        safe, held = safety.filter(new_targets.numpy(), state.q, now - state.time, tactile_age)
        hand.command(safe)
        t_cmd = time.monotonic()
        stats.compute.append(t_cmd - t_read)
        if frame is not None:
            stats.latencies.append(t_cmd - frame.arrival)
        targets = torch.as_tensor(safe)
        inc = torch.zeros(16, dtype=torch.float64) if held else new_inc
        prev_action = a
        stats.holds += int(held)
        stats.steps += 1
        if recorder is not None:
            recorder.append(time=np.array(now), q=state.q, tau=state.tau, q_target=safe, action=a,
                            obs=obs, held=np.array(held))
    stats.ended = time.monotonic()
    return stats


# --- command line ----------------------------------------------------------------------------
def add_arguments(parser: argparse.ArgumentParser) -> None:
    from copskin.errors import positive_float, positive_int

    parser.add_argument("--policy", required=True, help="policy.onnx or policy.pt from `copskin export`")
    parser.add_argument("--sidecar", default=None, help="policy.yaml (default: next to the policy)")
    parser.add_argument("--xela", default=None, help="ws://HOST:PORT of the XELA server "
                        "(default with --hand emulator: an in-process emulator on loopback)")
    parser.add_argument("--hand", choices=("emulator", "ideal"), default="emulator",
                        help="'emulator': MuJoCo hand serving the XELA stream too; 'ideal': a first-order "
                        "stand-in (a real driver subclasses copskin.hardware.hand.Hand)")
    parser.add_argument("--calibration", default=None, help="XELA calibration YAML (counts → N, rotations)")
    parser.add_argument("--steps", type=positive_int, default=None, help="ticks to run (default: until Ctrl-C)")
    parser.add_argument("--max-step", type=positive_float, default=0.05, help="largest target change per tick (rad)")
    parser.add_argument("--max-age", type=positive_float, default=0.1, help="watchdog: largest data age (s)")
    parser.add_argument("--record", default=None, help="HDF5 file recording every tick")


def _record_fields(obs_dim: int) -> dict:
    from .recorder import Field

    return {"time": Field((), "f8"), "q": Field((16,), "f8"), "tau": Field((16,), "f8"),
            "q_target": Field((16,), "f8"), "action": Field((16,), "f8"), "obs": Field((obs_dim,), "f4"),
            "held": Field((), "?")}


def _check_args(args):
    """``(sidecar, policy, calibration)`` of the command line, every argument checked before the
    hand, the stream or the recorder start; a :class:`~copskin.errors.UsageError` names the path
    as the user typed it."""
    import yaml

    from copskin.errors import UsageError, input_file, output_file, user_input

    input_file(args.policy, "--policy")
    if Path(args.policy).suffix not in (".onnx", ".pt"):
        raise UsageError(f"--policy {args.policy}: expected a .onnx or .pt file from copskin export")
    if args.sidecar is not None:
        side_path = input_file(args.sidecar, "--sidecar")
        where = f"--sidecar {args.sidecar}"
    else:
        side_path = Path(args.policy).with_name("policy.yaml")
        if not side_path.is_file():
            raise UsageError(f"--policy {args.policy}: no policy.yaml next to it (copskin export writes one; "
                             f"or give --sidecar)")
        where = f"--policy {args.policy}: its policy.yaml"
    if args.xela is None and args.hand != "emulator":
        raise UsageError(f"--xela: required with --hand {args.hand} (ws://HOST:PORT of the XELA server)")
    if args.xela is not None and not args.xela.startswith(("ws://", "wss://")):
        raise UsageError(f"--xela {args.xela!r}: expected ws://HOST:PORT")
    if args.record:
        if Path(args.record).is_file():
            raise UsageError(f"--record {args.record}: exists; recordings are not overwritten, choose a new name")
        output_file(args.record, "--record")
    with user_input(where, (ValueError, KeyError, TypeError)):
        side = _read_sidecar(side_path)
        ObservationBuilder(side)  # the layout it promises can be built here
    # a file that is no model: ONNX Runtime and TorchScript raise RuntimeError subclasses
    flag = f"--policy {args.policy}"
    with user_input(flag, (ValueError, RuntimeError), fields={"policy": flag}):
        policy = Policy(args.policy)
    calibration = None
    if args.calibration:
        from .calibration import XelaCalibration

        input_file(args.calibration, "--calibration")
        with user_input(f"--calibration {args.calibration}", (ValueError, yaml.YAMLError)):
            calibration = XelaCalibration.load(args.calibration)
    return side, policy, calibration


def run(args: argparse.Namespace) -> int:
    from rich.console import Console

    from copskin.errors import UsageError

    from .hand import IdealHand, SafetyConfig, SafetyLayer
    from .xela import XelaClient

    side, policy, calibration = _check_args(args)
    console = Console()
    emulator = None
    if args.hand == "emulator":
        from .emulator import XelaEmulator
        from .sim import SimForces, SimHand, probe_scene
        from .sources import ResponseSource, TaxelResponse

        sim = probe_scene("index_tip", force=1.0)
        hand = SimHand(sim)
        if args.xela is None:
            from .calibration import XelaCalibration
            truth = XelaCalibration.nominal_for()
            emulator = XelaEmulator(ResponseSource(SimForces(sim), TaxelResponse(truth, noise=0.0)),
                                    port=0, rate=100.0).start_background()
            args.xela, calibration = emulator.url, truth
    else:
        hand = IdealHand(kp=float(side["action"].get("kp", 3.0)))
    act = side["action"]
    safety = SafetyLayer(SafetyConfig(lower=np.array(act["joint_lower_rad"]), upper=np.array(act["joint_upper_rad"]),
                                      max_step=args.max_step, kp=float(act.get("kp", 3.0)), max_age=args.max_age))
    stopping = {"flag": False}
    previous = signal.signal(signal.SIGINT, lambda *_: stopping.update(flag=True))
    recorder = None
    try:
        with XelaClient(args.xela, calibration=calibration, tare_on_connect=False, stale_after=args.max_age) as client:
            if not client.wait_for(lambda _stats: client.latest() is not None, 10.0):
                raise UsageError(f"--xela {args.xela}: no frame within 10 s (is the XELA server running there?)")
            if args.record:
                from .recorder import Recorder
                recorder = Recorder(args.record, _record_fields(ObservationBuilder(side).dim))
            console.print(f"deploying {args.policy} ({side['representation']}, {side['control']['rate_hz']:g} Hz) "
                          f"on the {args.hand} hand; Ctrl-C stops")
            stats = run_loop(policy, side, client, hand, safety, args.steps, recorder, stop=lambda: stopping["flag"])
    finally:
        signal.signal(signal.SIGINT, previous)
        if recorder is not None:
            recorder.close()
        if emulator is not None:
            emulator.stop_background()
        hand.close()
    s = stats.summary()
    console.print(f"{s['steps']} ticks at {s['rate_hz']:.1f} Hz, {s['holds']} holds, {s['overruns']} overruns; "
                  f"frame arrival → command {s['latency_median_ms']:.2f} ms median, {s['latency_p99_ms']:.2f} ms p99 "
                  f"(tick compute {s['compute_median_ms']:.2f} / {s['compute_p99_ms']:.2f} ms); "
                  f"safety {safety.counters}")
    return 0
