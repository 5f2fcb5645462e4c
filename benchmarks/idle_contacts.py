"""False contacts on an idle skin and lost contacts under presses: the paper's CoP estimator
with and without the hardware contact gate (copskin/hardware/contact_gate.py).

Idle: ``--seconds`` of frames at ``--rate`` Hz, all 18 modules, either synthetic (the
emulator's skin model: per-axis Gaussian noise ``--noise`` counts at the nominal 700 counts/N,
tared exactly) or a recording (``--recording FILE``: its ``counts``, tared over the first
``--tare-frames`` rows, decoded with ``--calibration`` or the nominal one, at the rate of its
``time`` dataset; the hand must be idle throughout — ``copskin hw check --no-press --seconds 60
--record idle.h5`` records one). Reported per module and over the hand: false-contact *onsets* per module per
minute (a frame active after an inactive one), the fraction of frames active, and the largest
phantom force (N).

Presses (synthetic only): scripted presses on the four fingertips (0–``--peak`` N, the
emulator's ScriptedPresses) with the same noise; a frame whose true contact force is
≥ ``--true-min`` N and whose module is reported inactive is a lost contact.

    PYTHONPATH=. python benchmarks/idle_contacts.py [--seconds 60] [--rate 100] [--noise 3.5]
                                                    [--recording idle.h5 --calibration skin.yaml]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from copskin.hardware.calibration import XelaCalibration
from copskin.hardware.contact_gate import ContactGate
from copskin.hardware.protocol import Layout
from copskin.tactile.cop import CoPModel
from copskin.tactile.xela import allegro_right


def idle_forces(args, layout):
    """``(F, T, 3)`` sensor-frame taxel forces of an idle skin."""
    if args.recording:
        from copskin.hardware.recorder import read_recording

        cal = XelaCalibration.load(args.calibration) if args.calibration else XelaCalibration.nominal_for(layout)
        rec = read_recording(args.recording, fields=["counts", "time"])
        dt = np.diff(rec["time"])
        args.rate = float(1.0 / np.median(dt[dt > 0]))  # the recording's own rate
        counts = rec["counts"].astype(np.float64)
        if len(counts) <= args.tare_frames:
            raise SystemExit(f"--recording: {len(counts)} rows, not more than --tare-frames {args.tare_frames}")
        offset = counts[:args.tare_frames].mean(0)
        return cal.taxel_to_sensor(cal.counts_to_taxel_forces(counts[args.tare_frames:], offset))
    cal = XelaCalibration.nominal_for(layout)
    F = int(args.seconds * args.rate)
    rng = np.random.default_rng(args.seed)
    counts = np.rint(cal.offset + rng.normal(0, args.noise, (F, layout.num_taxels, 3)))
    return cal.taxel_to_sensor(cal.counts_to_taxel_forces(counts))


def active_runs(active: np.ndarray) -> int:
    """Onsets: frames active after an inactive frame (the first frame counts if active)."""
    a = np.asarray(active, bool)
    return int(a[0]) + int(np.count_nonzero(a[1:] & ~a[:-1]))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--rate", type=float, default=100.0)
    ap.add_argument("--noise", type=float, default=3.5, help="per-axis noise, counts (3.5 ≈ 5 mN)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--recording", default=None)
    ap.add_argument("--calibration", default=None)
    ap.add_argument("--tare-frames", type=int, default=100)
    ap.add_argument("--peak", type=float, default=1.5)
    ap.add_argument("--true-min", type=float, default=0.1)
    ap.add_argument("--gate-noise", type=float, default=None,
                    help="scale the gate's thresholds for this per-axis noise (N; ContactGate.for_noise); "
                         "default: the fixed defaults")
    args = ap.parse_args()
    torch.set_num_threads(1)
    layout = Layout.allegro_right()
    arrays = allegro_right()
    forces = idle_forces(args, layout)
    F = len(forces)
    minutes = F / args.rate / 60.0
    t0 = time.perf_counter()
    rows, tot_raw, tot_gate, worst_raw, worst_gate = [], 0, 0, 0.0, 0.0  # gated: the load Σ‖f_i‖ kept
    make_gate = (ContactGate if args.gate_noise is None else
                 lambda arr: ContactGate.for_noise(arr, args.gate_noise))
    gate = make_gate([arrays[n] for n in layout.names])
    gated_active = np.zeros((F, len(layout.names)), bool)
    gated_force = np.zeros((F, len(layout.names)))
    t_gate = time.perf_counter()
    for k in range(F):
        gate([forces[k, layout.slice(n)] for n in layout.names])
        gated_active[k] = gate.state
        gated_force[k] = gate.load  # the kept component's load, on or off
    t_gate = (time.perf_counter() - t_gate) / F
    # baseline of the cost: the paper-method CoP of the same 18 modules, one frame at a time
    from copskin.tactile.multi import MultiCoPModel

    multi = MultiCoPModel([arrays[n] for n in layout.names], method="paper")
    n_base = min(F, 300)
    t_cop = time.perf_counter()
    with torch.no_grad():
        for k in range(n_base):
            multi.taxels_to_cop([torch.as_tensor(forces[k, layout.slice(n)]) for n in layout.names])
    t_cop = (time.perf_counter() - t_cop) / n_base
    for m, n in enumerate(layout.names):
        model = CoPModel(arrays[n], method="paper", learnable=False)
        with torch.no_grad():
            res = model.taxels_to_cop(torch.as_tensor(forces[:, layout.slice(n)]))
        act = res.active.numpy()
        fmax = float(res.force.norm(dim=-1).max())
        on_raw, on_gate = active_runs(act), active_runs(gated_active[:, m])
        tot_raw, tot_gate = tot_raw + on_raw, tot_gate + on_gate
        worst_raw, worst_gate = max(worst_raw, fmax), max(worst_gate, float(gated_force[:, m].max()))
        rows.append((n, on_raw / minutes, act.mean(), fmax, on_gate / minutes, gated_active[:, m].mean()))
    src = "recording " + args.recording if args.recording else f"synthetic, noise {args.noise:g} counts"
    print(f"gate: eps {gate.eps:.3f} N, on {gate.on:.3f} N, off {gate.off:.3f} N")
    print(f"idle: {F} frames ({F / args.rate:.0f} s at {args.rate:g} Hz), {src}; {time.perf_counter() - t0:.1f} s")
    print(f"{'module':18s} {'raw onsets/min':>15s} {'raw active':>11s} {'raw max N':>10s} "
          f"{'gated onsets/min':>17s} {'gated active':>13s}")
    for n, a, b, c, d, e in rows:
        print(f"{n:18s} {a:15.2f} {b:11.5f} {c:10.3f} {d:17.2f} {e:13.5f}")
    M = len(layout.names)
    print(f"whole hand: raw {tot_raw / minutes / M:.2f} false-contact onsets per module per minute "
          f"(largest phantom {worst_raw:.3f} N); gated {tot_gate / minutes / M:.2f} "
          f"(largest component load {worst_gate:.3f} N vs on {gate.on:g} N)")
    print(f"cost per whole-hand frame: gate {t_gate * 1e3:.3f} ms, paper CoP {t_cop * 1e3:.3f} ms "
          f"(gate / CoP = {t_gate / t_cop:.2f})")
    if args.recording:
        return
    from copskin.hardware.sources import ScriptedPresses

    tips = ("index_tip", "middle_tip", "ring_tip", "thumb_tip")
    src = ScriptedPresses(modules=tips, peak=args.peak, rate=args.rate)
    rng = np.random.default_rng(args.seed + 1)
    cal = XelaCalibration.nominal_for(layout)
    gate = make_gate([arrays[n] for n in tips])
    models = [CoPModel(arrays[n], method="paper", learnable=False) for n in tips]
    lost_raw = lost_gate = checked = 0
    dpoint = []
    for k in range(int(4 * args.rate)):  # two press periods
        clean = src.forces(k, 0.0)
        counts = np.rint(cal.forces_to_counts(clean) + rng.normal(0, args.noise, clean.shape))
        f = cal.taxel_to_sensor(cal.counts_to_taxel_forces(counts))
        per = [f[layout.slice(n)] for n in tips]
        g = gate(per)
        for i, n in enumerate(tips):
            true = float(src.press(n, k)[0].norm())
            if true < args.true_min:
                continue
            checked += 1
            with torch.no_grad():
                r = models[i].taxels_to_cop(torch.as_tensor(per[i]))
                q = models[i].taxels_to_cop(torch.as_tensor(g[i]))
            lost_raw += int(not bool(r.active))
            lost_gate += int(not gate.state[i])
            dpoint.append(float((r.point - q.point).norm()) * 1e3)
    print(f"presses: {checked} module-frames with a true contact >= {args.true_min:g} N: lost raw {lost_raw}, "
          f"gated {lost_gate}; gated vs raw point: median {np.median(dpoint):.4f} mm, max {np.max(dpoint):.4f} mm")


if __name__ == "__main__":
    main()
