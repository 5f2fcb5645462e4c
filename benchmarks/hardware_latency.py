"""Latency of the hardware tactile path, whole hand, on CPU: frame arrival → CoP-ready.

For each whole-hand XELA frame (368 taxels, all 18 modules pressed), timed from the moment
the message text is in hand (its arrival) to the per-module CoP:

1. ``parse``  — JSON + validation + stream → module reorder (:func:`parse_frame`);
2. ``decode`` — counts → taxel-frame newtons → sensor frame (calibrated rotations);
3. ``split``  — per-module torch views;
4. ``cop``    — :class:`~copskin.tactile.multi.MultiCoPModel` over the 18 modules.

The baseline, run in the same process on the same frames, is step 1 alone (what any client
must pay to read a frame). Prints median and p99 of each stage and of the whole path, and the
ratio of the whole path to the baseline.

``--loopback SECONDS`` also runs ``copskin emulate`` (scripted fingertip presses, 100 Hz) in a
subprocess on a loopback port and measures, in the real client's ``on_frame`` callback,
server time stamp → arrival (encode + WebSocket + loopback) and arrival → CoP ready.

    PYTHONPATH=. python benchmarks/hardware_latency.py [--frames 2000] [--method paper|refined]
                                                       [--loopback 10]
"""

from __future__ import annotations

import argparse
import os
import platform
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from copskin.hardware.protocol import Layout, encode_whole, parse_frame
from copskin.hardware.sources import ResponseSource, ScriptedPresses, TaxelResponse
from copskin.hardware.xela import XelaDecoder
from copskin.tactile import xela
from copskin.tactile.multi import MultiCoPModel


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--frames", type=int, default=2000)
    ap.add_argument("--warmup", type=int, default=100)
    ap.add_argument("--method", choices=("paper", "refined"), default="paper")
    ap.add_argument("--dtype", choices=("float64", "float32"), default="float64")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--loopback", type=float, default=0.0, metavar="SECONDS",
                    help="also measure over a loopback WebSocket for this long")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    dtype = getattr(torch, args.dtype)

    layout = Layout.allegro_right()
    skin = TaxelResponse.randomized(seed=0, noise=3.5)
    src = ResponseSource(ScriptedPresses(modules=layout.names, rate=100.0), skin, rate=100.0)
    texts = [encode_whole(i, time.time(), src.frame(i, 0.0)[0], layout) for i in range(200)]
    decoder = XelaDecoder(skin.truth)
    model = MultiCoPModel(xela.allegro_right(), method=args.method)
    slices = [layout.slice(n) for n in layout.names]

    stages = ("parse", "decode", "split", "cop")
    t = {s: np.zeros(args.frames) for s in stages}
    base = np.zeros(args.frames)
    active = 0
    for i in range(-args.warmup, args.frames):
        text = texts[i % len(texts)]
        # the baseline: parsing alone
        b0 = time.perf_counter()
        parse_frame(text, layout)
        b1 = time.perf_counter()
        # the whole path
        t0 = time.perf_counter()
        raw = parse_frame(text, layout)
        t1 = time.perf_counter()
        frame = decoder.decode(raw, t0)
        t2 = time.perf_counter()
        forces = torch.from_numpy(frame.forces).to(dtype)
        per_module = [forces[sl] for sl in slices]
        t3 = time.perf_counter()
        with torch.no_grad():
            res = model.taxels_to_cop(per_module)
        t4 = time.perf_counter()
        if i >= 0:
            base[i] = b1 - b0
            for s, (a, b) in zip(stages, ((t0, t1), (t1, t2), (t2, t3), (t3, t4))):
                t[s][i] = b - a
            active += int(res.active.sum())
    total = sum(t.values())
    ms = lambda x, q: 1e3 * float(np.quantile(x, q))  # noqa: E731
    print(f"hardware path latency, whole hand (368 taxels, 18 modules), {args.frames} frames, "
          f"method={args.method}, {args.dtype}, torch threads={args.threads}, {platform.processor() or platform.machine()}")
    print(f"active modules per frame (mean): {active / args.frames:.1f} / 18")
    print(f"{'stage':<22}{'median ms':>11}{'p99 ms':>9}")
    print(f"{'baseline: parse only':<22}{ms(base, 0.5):>11.3f}{ms(base, 0.99):>9.3f}")
    for s in stages:
        print(f"{s:<22}{ms(t[s], 0.5):>11.3f}{ms(t[s], 0.99):>9.3f}")
    print(f"{'arrival -> CoP':<22}{ms(total, 0.5):>11.3f}{ms(total, 0.99):>9.3f}")
    print(f"ratio whole path / baseline: median {np.median(total) / np.median(base):.2f}x, "
          f"p99 {np.quantile(total, 0.99) / np.quantile(base, 0.99):.2f}x")


    if args.loopback > 0:
        loopback(args, model, layout)


def loopback(args, model, layout) -> None:
    from copskin.hardware.calibration import XelaCalibration
    from copskin.hardware.xela import XelaClient

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    root = Path(__file__).resolve().parents[1]
    env = dict(os.environ, PYTHONPATH=str(root))
    with tempfile.TemporaryDirectory() as tmp:
        cal = Path(tmp) / "skin.yaml"
        proc = subprocess.Popen([sys.executable, "-m", "copskin.cli", "emulate", "--port", str(port),
                                 "--duration", str(args.loopback + 30), "--calibration-out", str(cal)],
                                env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        try:
            for line in proc.stdout:
                if "calibration" in line:
                    break
            slices = [layout.slice(n) for n in layout.names]
            transport, pipeline = [], []

            def on_frame(frame):
                forces = torch.from_numpy(frame.forces)
                with torch.no_grad():
                    model.taxels_to_cop([forces[sl] for sl in slices])
                mono, wall = time.monotonic(), time.time()
                transport.append(wall - (mono - frame.arrival) - frame.time)
                pipeline.append(mono - frame.arrival)

            with XelaClient(f"ws://127.0.0.1:{port}", calibration=XelaCalibration.load(cal),
                            tare_on_connect=False, on_frame=on_frame) as cl:
                cl.wait_for(lambda st: st.accepted >= 1, 30.0)
                n0 = len(pipeline)
                time.sleep(args.loopback)
                st = cl.stats()
            tr, pl = np.array(transport[n0:]), np.array(pipeline[n0:])
        finally:
            proc.terminate()
            proc.wait(10)
    print(f"loopback, {len(pl)} frames in {args.loopback:.0f} s ({st.rate_hz:.1f} Hz, rejected {st.total_rejected}, "
          f"missed {st.missed}), emulator in a subprocess:")
    print(f"{'server stamp -> arrival':<26}{1e3 * np.median(tr):>8.3f} ms median{1e3 * np.quantile(tr, 0.99):>8.3f} ms p99")
    print(f"{'arrival -> CoP (client)':<26}{1e3 * np.median(pl):>8.3f} ms median{1e3 * np.quantile(pl, 0.99):>8.3f} ms p99")


if __name__ == "__main__":
    main()
