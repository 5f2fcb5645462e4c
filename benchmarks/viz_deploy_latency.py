"""Cost of ``copskin deploy --viz`` on the control loop: tick latency with and without the viewer.

Runs ``copskin deploy``'s loop (:func:`copskin.hardware.deploy.run_loop`) with a shipped policy
(``policies/balance/cop``, ONNX) on the emulated hand (one MuJoCo simulation serving the XELA
stream over loopback at 100 Hz and the hand) for ``--steps`` ticks at the policy's 20 Hz, in
one process, under five conditions in this order: the baseline (no viewer), the viewer running
with no page open, the viewer sending to a *remote* page (a separate process that holds a viser
WebSocket and discards what it receives: what a browser on another machine costs this
process), the viewer with its page open in headless Chromium on this machine (skipped without
one; software WebGL competes with the loop for the CPU), and the baseline again (drift check). Per condition: tick compute (hand read → command) and
frame arrival → command, median and p99, the achieved rate, holds and overruns; then the
ratios of the viewer conditions to the mean of the two baselines, and the CPU used meanwhile by
this process (loop, emulator, viewer) and by the browser (all its processes), in % of one core.

    PYTHONPATH=. python benchmarks/viz_deploy_latency.py --steps 400
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
_TICK = os.sysconf("SC_CLK_TCK")


def _cpu_seconds(pid="self") -> float:
    """utime + stime of a process (s), from /proc (0 where unreadable)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / _TICK
    except (OSError, IndexError, ValueError):
        return 0.0


def _browser_cpu_seconds(marker: str = "copskin-chromium-") -> float:
    """CPU seconds of every process whose command line holds ``marker`` (the headless browser)."""
    total = 0.0
    for pid in os.listdir("/proc"):
        if pid.isdigit():
            try:
                with open(f"/proc/{pid}/cmdline", "rb") as f:
                    if marker.encode() in f.read():
                        total += _cpu_seconds(pid)
            except OSError:
                pass
    return total


def _setup(policy_path: Path):
    from copskin.hardware.calibration import XelaCalibration
    from copskin.hardware.deploy import Policy, load_sidecar
    from copskin.hardware.emulator import XelaEmulator
    from copskin.hardware.hand import SafetyConfig, SafetyLayer
    from copskin.hardware.sim import SimForces, SimHand, probe_scene
    from copskin.hardware.sources import ResponseSource, TaxelResponse
    from copskin.hardware.xela import XelaClient

    side = load_sidecar(policy_path.with_name("policy.yaml"))
    sim = probe_scene("index_tip", force=1.0)
    truth = XelaCalibration.nominal_for()
    emu = XelaEmulator(ResponseSource(SimForces(sim), TaxelResponse(truth, noise=0.0)), port=0,
                       rate=100.0).start_background()
    client = XelaClient(emu.url, calibration=truth, tare_on_connect=False).start()
    if not client.wait_for(lambda s: s.accepted >= 20, 20.0):
        raise SystemExit(f"no frames from the emulator: {client.explain()}")
    act = side["action"]
    safety = SafetyLayer(SafetyConfig(lower=np.array(act["joint_lower_rad"]), upper=np.array(act["joint_upper_rad"]),
                                      max_step=0.05, kp=float(act.get("kp", 3.0)), max_age=0.1))
    return side, Policy(str(policy_path)), sim, SimHand(sim), client, safety, emu


def _run(name, steps, side, policy, hand, client, safety, tap=None) -> dict:
    from copskin.hardware.deploy import run_loop

    wall, cpu, bcpu = time.monotonic(), _cpu_seconds(), _browser_cpu_seconds()
    stats = run_loop(policy, side, client, hand, safety, steps, tap=tap)
    wall = time.monotonic() - wall
    s = stats.summary()
    s["name"] = name
    s["cpu"] = (_cpu_seconds() - cpu) / wall
    s["browser_cpu"] = (_browser_cpu_seconds() - bcpu) / wall
    print(f"{name:28s} compute median {s['compute_median_ms']:6.2f} ms  p99 {s['compute_p99_ms']:7.2f} ms | "
          f"arrival->command median {s['latency_median_ms']:6.2f} ms  p99 {s['latency_p99_ms']:7.2f} ms | "
          f"{s['rate_hz']:5.1f} Hz, {s['holds']} holds, {s['overruns']} overruns | CPU: this process "
          f"{100 * s['cpu']:.0f} %, browser {100 * s['browser_cpu']:.0f} % of one core", flush=True)
    return s


_SINK = """
import sys, viser
from websockets.sync.client import connect
with connect(sys.argv[1], subprotocols=["viser-v" + viser.__version__], max_size=None) as ws:
    while True:
        ws.recv()
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=400, help="ticks per condition (20 Hz)")
    ap.add_argument("--policy", default=str(ROOT / "policies/balance/cop/policy.onnx"))
    ap.add_argument("--fps", type=float, default=10.0, help="viewer updates per second (deploy --viz-fps default: 10)")
    args = ap.parse_args()
    torch.set_num_threads(1)
    from copskin.hardware.deploy import DeployTap
    from copskin.viz.browser import BrowserError, HeadlessChromium, find_chromium
    from copskin.viz.server import Viewer
    from copskin.viz.sources import TapSource

    side, policy, sim, hand, client, safety, emu = _setup(Path(args.policy))
    rows = []
    try:
        rows.append(_run("baseline (no viewer)", args.steps, side, policy, hand, client, safety))

        def with_viewer(name, browser: bool, sink: bool = False):
            tap = DeployTap()
            viewer = Viewer(TapSource(tap, client), port=0, fps=args.fps, model=sim.model,
                            obs_names=side["observation"]["layout"],
                            trace_modules=tuple(side["observation"]["modules"]))
            viewer.start()
            page = proc = None
            try:
                if sink:
                    import subprocess
                    import sys

                    proc = subprocess.Popen([sys.executable, "-c", _SINK, viewer.url.replace("http://", "ws://")])
                    time.sleep(3.0)
                    if proc.poll() is not None:
                        raise SystemExit("the remote-page stand-in could not connect")
                if browser:
                    page = HeadlessChromium()
                    page.open(viewer.url)
                    time.sleep(5.0)  # the page has loaded the scene
                frames0 = viewer.frames
                s = _run(name, args.steps, side, policy, hand, client, safety, tap=tap)
                s["page_updates"] = viewer.frames - frames0
            finally:
                if proc is not None:
                    proc.terminate()
                    proc.wait(10)
                if page is not None:
                    page.close()
                viewer.stop()
            return s

        rows.append(with_viewer(f"viewer {args.fps:g} fps, no page", False))
        rows.append(with_viewer(f"viewer {args.fps:g} fps, remote page", False, sink=True))
        if find_chromium() is not None:
            try:
                rows.append(with_viewer(f"viewer {args.fps:g} fps + Chromium", True))
            except BrowserError as e:
                print(f"(headless Chromium did not start: {e})")
        else:
            print("(no Chromium: the condition with an open page is skipped)")
        rows.append(_run("baseline again", args.steps, side, policy, hand, client, safety))
    finally:
        client.stop()
        emu.stop_background()
        hand.close()
    base = [r for r in rows if r["name"].startswith("baseline")]
    med = np.mean([r["compute_median_ms"] for r in base])
    p99 = np.mean([r["compute_p99_ms"] for r in base])
    lat = np.mean([r["latency_median_ms"] for r in base])
    for r in rows:
        if r["name"].startswith("viewer"):
            print(f"ratio {r['name']} / baseline: compute median x{r['compute_median_ms'] / med:.2f}, "
                  f"p99 x{r['compute_p99_ms'] / p99:.2f}, arrival->command median x{r['latency_median_ms'] / lat:.2f} "
                  f"({r.get('page_updates', 0)} page updates)")


if __name__ == "__main__":
    main()
