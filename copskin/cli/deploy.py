"""``copskin deploy``: run an exported policy on a hand, at the policy rate, safely.

Each control tick is :func:`copskin.hardware.deploy.run_loop` (its module docstring lists the
steps: hand and XELA frame read, the training observation, the policy, the action pipeline, the
safety layer, the optional recording); the rate comes from the export's sidecar ``policy.yaml``
(20 Hz for the paper's tasks). ``--no-contact-gate``, ``--cop-method`` and ``--cop-normal`` set
how the observation's touch is estimated (:class:`~copskin.hardware.policy.ObservationBuilder`).

Start-up (:mod:`copskin.hardware.bringup`): wait for the first valid frame (else fail with what arrived and
why it was refused), measure the stream rate, derive the watchdog's ``--max-age`` from it
unless given (``max(0.1 s, 2.5 / rate)``), and **tare at rest** over ``--tare-seconds``
unless ``--no-tare`` (refused, exit 2, when any taxel moves more than ``--rest-spread``
counts: the hand must be still and untouched). Without a tare, a real hand read with the
nominal offset 32768 shows ≈ −5.5 N per taxel at rest. ``kill -USR1 <pid>`` re-tares while
running (only with nothing touching the skin; a refused re-tare keeps the old offsets).

Fail-safe: when the watchdog has held position for more than ``--max-hold`` consecutive
ticks (stalled or refused stream, stale joints), the hand is sent its last safe target once
more, the loop stops and the command exits with status 3 and the reason.

Ctrl-C stops cleanly: the hand keeps its last safe target, the client and the recorder close.
``--viz`` serves the web viewer (:mod:`copskin.viz`, the ``viz`` extra; imported only then) on
``--viz-port``: the hand at ``q``, a translucent hand at the commanded target, the taxels and
CoP of the frame used, the observed modules' force traces and the policy's contact inputs.
The loop hands each tick to a :class:`~copskin.hardware.deploy.DeployTap` (one assignment) and the viewer reads it in
its own thread at its own rate (``benchmarks/viz_deploy_latency.py`` measures the cost).

``--hand emulator`` runs one MuJoCo simulation in this process that serves both the XELA
stream (a WebSocket server on loopback, through the skin response model) and the hand, with a
probe pressing a fingertip, so touch follows the policy's motion.
"""

from __future__ import annotations

import argparse
import logging
import signal
import threading
from pathlib import Path

import numpy as np
import torch

from copskin.cli._args import add_cop_estimator
from copskin.errors import (UsageError, input_file, nonnegative_int, output_file, port, positive_float, positive_int,
                            user_input)
from copskin.hardware.bringup import BringupError, derive_max_age, first_frame, measure_rate, tare_at_rest
from copskin.hardware.calibration import XelaCalibration
from copskin.hardware.deploy import DeployTap, gate_noise, record_fields, run_loop
from copskin.hardware.emulator import XelaEmulator
from copskin.hardware.hand import IdealHand, SafetyConfig, SafetyLayer
from copskin.hardware.policy import ObservationBuilder, Policy, _read_sidecar, deploy_estimator
from copskin.hardware.sim import SimForces, SimHand, probe_scene
from copskin.hardware.sources import ResponseSource, TaxelResponse
from copskin.hardware.xela import XelaClient

__all__ = ["add_arguments", "run", "EXIT_NOT_READY", "EXIT_ABORTED"]

EXIT_NOT_READY = 2  # start-up failed (no valid frame, not at rest): a UsageError, as every user error
EXIT_ABORTED = 3  # the watchdog held longer than --max-hold ticks

log = logging.getLogger(__name__)


def add_arguments(parser: argparse.ArgumentParser) -> None:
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
    parser.add_argument("--max-age", type=positive_float, default=None,
                        help="watchdog: largest data age (s); default max(0.1, 2.5 / measured stream rate)")
    parser.add_argument("--max-hold", type=nonnegative_int, default=10,
                        help="stop the hand and exit 3 after this many consecutive held ticks (default 10)")
    parser.add_argument("--no-tare", action="store_true",
                        help="keep the calibration file's offsets (default: tare at rest on connect)")
    parser.add_argument("--tare-seconds", type=positive_float, default=1.0, help="length of the at-rest tare window (s)")
    parser.add_argument("--rest-spread", type=positive_float, default=150.0,
                        help="refuse to start when a taxel moves more than this many counts during the tare")
    parser.add_argument("--no-contact-gate", action="store_true",
                        help="feed the CoP the raw taxel forces (default: connected active set + hysteresis, "
                             "no phantom contact from idle noise)")
    add_cop_estimator(parser)
    parser.add_argument("--record", default=None, help="HDF5 file recording every tick")
    parser.add_argument("--viz", action="store_true",
                        help="serve the web viewer of the running loop (hand, targets, taxels, CoP, policy input)")
    parser.add_argument("--viz-port", type=port, default=8080, help="port of the --viz page (default 8080; 0: any)")
    parser.add_argument("--viz-fps", type=positive_float, default=10.0, help="--viz page updates per second (default 10)")


def _check_args(args):
    """``(sidecar, policy, calibration)`` of the command line, every argument checked before the
    hand, the stream or the recorder start; a :class:`~copskin.errors.UsageError` names the path
    as the user typed it."""
    import yaml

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
    if getattr(args, "viz", False):
        try:
            import viser  # noqa: F401
        except ImportError:
            raise UsageError("--viz: needs the 'viz' extra (pip install 'copskin[viz]': viser)") from None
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
        input_file(args.calibration, "--calibration")
        with user_input(f"--calibration {args.calibration}", (ValueError, yaml.YAMLError)):
            calibration = XelaCalibration.load(args.calibration)
    return side, policy, calibration


def _start_stream(client, args, console, tare: bool, exact: bool = False) -> tuple[float, float]:
    """First frame, rate, tare: the start-up of the module docstring; ``(max age s, rate Hz)``.
    ``exact``: the calibration is the emulated skin's truth (no tare needed, no warning)."""
    first = first_frame(client, 10.0)
    rate = measure_rate(client, 1.0)
    if args.max_age is None:
        max_age = derive_max_age(rate)
        console.print(f"stream: {rate:.1f} Hz ({first.source}); watchdog max data age {max_age:.2f} s "
                      f"= max(0.1, 2.5 periods) (--max-age overrides)")
    else:
        max_age = args.max_age
        console.print(f"stream: {rate:.1f} Hz ({first.source}); watchdog max data age {max_age:.2f} s (--max-age)")
    if tare:
        frames = max(5, int(round(rate * args.tare_seconds)))
        tare_at_rest(client, frames, timeout=10.0 + 3 * frames / rate)
        console.print(f"tared at rest over {frames} frames ({frames / rate:.1f} s, every taxel within "
                      f"{args.rest_spread:g} counts)")
    elif client.decoder.calibration.nominal and first.source == "counts" and not exact:
        console.print("[yellow]warning: no tare and a nominal calibration: idle taxels read far from 0 N[/yellow]")
    return max_age, rate


def _gate_noise(client, side: dict, console) -> float | None:
    """:func:`copskin.hardware.deploy.gate_noise` of the observed modules, printed; None without a tare."""
    sigma = gate_noise(client, side["observation"]["modules"])
    if sigma is not None:
        console.print(f"contact gate: idle noise {sigma * 1e3:.1f} mN per axis (median, from the tare)")
    return sigma


def run(args: argparse.Namespace) -> int:
    from rich.console import Console

    side, policy, calibration = _check_args(args)
    console = Console()
    # one torch thread: the tick's tensors are tiny, and on a loaded machine a second intra-op
    # thread made every small op wait for it (refined estimator: 200 ms per tick with 2 threads
    # against 20 ms with 1 at load 2 on 2 cores, benchmarks/deploy_cop.py)
    torch.set_num_threads(1)
    emulator, tare, model = None, not args.no_tare, None
    if args.hand == "emulator":
        sim = probe_scene("index_tip", force=1.0)
        hand = SimHand(sim)
        model = sim.model
        if args.xela is None:
            truth = XelaCalibration.nominal_for()
            emulator = XelaEmulator(ResponseSource(SimForces(sim), TaxelResponse(truth, noise=0.0)),
                                    port=0, rate=100.0).start_background()
            args.xela, calibration, tare = emulator.url, truth, False  # the emulated skin's truth: no tare
    else:
        hand = IdealHand(kp=float(side["action"].get("kp", 3.0)))
    act = side["action"]
    stopping = {"flag": False}
    previous = signal.signal(signal.SIGINT, lambda *_: stopping.update(flag=True))
    previous_usr1 = None
    recorder = None
    viewer = None
    code = 0
    try:
        with XelaClient(args.xela, calibration=calibration, tare_on_connect=False,
                        tare_max_spread=args.rest_spread) as client:
            try:
                max_age, rate = _start_stream(client, args, console, tare, exact=emulator is not None)
            except BringupError as e:  # the stream or the hand is not ready: the user's to fix
                raise UsageError(f"--xela {args.xela}: {e}") from None
            client.stale_after = max_age
            safety = SafetyLayer(SafetyConfig(lower=np.array(act["joint_lower_rad"]),
                                              upper=np.array(act["joint_upper_rad"]), max_step=args.max_step,
                                              kp=float(act.get("kp", 3.0)), max_age=max_age))
            if hasattr(signal, "SIGUSR1"):
                def retare_now():
                    fut = client.request_tare(max(5, int(round(rate * args.tare_seconds))))
                    fut.add_done_callback(lambda f: log.warning("deploy: re-tare %s", "done" if f.exception() is None
                                                                else f"refused: {f.exception()}"))

                # the handler only starts a thread: the main thread may hold the client's lock
                previous_usr1 = signal.signal(signal.SIGUSR1, lambda *_: threading.Thread(
                    target=retare_now, name="deploy-retare", daemon=True).start())
            if args.record:
                from copskin.hardware.recorder import Recorder
                recorder = Recorder(args.record, record_fields(ObservationBuilder(side).dim, client.layout.num_taxels))
            tap = None
            if getattr(args, "viz", False):
                from copskin.viz.server import Viewer
                from copskin.viz.sources import TapSource

                tap = DeployTap()
                viewer = Viewer(TapSource(tap, client, client.layout.num_taxels), port=args.viz_port, model=model,
                                fps=args.viz_fps, obs_names=side["observation"]["layout"],
                                trace_modules=tuple(side["observation"]["modules"])).start()
                console.print(f"viewer: open {viewer.url}")
            console.print(f"deploying {args.policy} ({side['representation']}, {side['control']['rate_hz']:g} Hz) "
                          f"on the {args.hand} hand; Ctrl-C stops")
            if side["representation"] not in ("base", "taxel", "bin"):
                method, normal = deploy_estimator(side, getattr(args, "cop_method", None),
                                                  getattr(args, "cop_normal", None))
                console.print(f"touch: CoP by the {method} estimator, normal-only force on the "
                              f"{'sensing surface' if normal == 'surface' else 'estimate'}'s normal "
                              f"(--cop-method {method} --cop-normal {normal})")
            stats = run_loop(policy, side, client, hand, safety, args.steps, recorder,
                             stop=lambda: stopping["flag"], max_holds=args.max_hold,
                             contact_gate=not args.no_contact_gate, gate_noise=_gate_noise(client, side, console),
                             tap=tap, cop_method=getattr(args, "cop_method", None),
                             cop_normal=getattr(args, "cop_normal", None))
            if stats.aborted:
                console.print(f"[red]deploy: stopped the hand: {stats.aborted}. Stream: {client.explain()}[/red]")
                code = EXIT_ABORTED
    finally:
        signal.signal(signal.SIGINT, previous)
        if previous_usr1 is not None:
            signal.signal(signal.SIGUSR1, previous_usr1)
        if recorder is not None:
            recorder.close()
        if viewer is not None:
            viewer.stop()
        if emulator is not None:
            emulator.stop_background()
        hand.close()
    s = stats.summary()
    console.print(f"{s['steps']} ticks at {s['rate_hz']:.1f} Hz, {s['holds']} holds, {s['overruns']} overruns; "
                  f"frame arrival → command {s['latency_median_ms']:.2f} ms median, {s['latency_p99_ms']:.2f} ms p99 "
                  f"(tick compute {s['compute_median_ms']:.2f} / {s['compute_p99_ms']:.2f} ms); "
                  f"safety {safety.counters}")
    return code
