"""Throughput of the taxel↔CoP mapping against a per-frame numpy loop, in the same process.

For a 4×4 patch and a curved fingertip, both methods, batch sizes 1…65536, float32:
forward (``taxels_to_cop``) and inverse (``cop_to_taxels``) sensor-frames per second, and
their ratio to the baseline: :mod:`copskin.tactile.reference`, a per-frame numpy loop of the
same equations (paper method). Then the latency of one whole-hand frame (18 modules,
:class:`~copskin.tactile.multi.MultiCoPModel`). Timings are medians of repeated runs; the
machine is shared, so read ratios rather than absolute numbers.

    python benchmarks/cop_throughput.py [--threads 2] [--quick]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import torch

from copskin.tactile import xela
from copskin.tactile.cop import CoPModel
from copskin.tactile.multi import MultiCoPModel
from copskin.tactile.reference import paper_cop_to_taxels, paper_taxels_to_cop
from copskin.tactile.roundtrip import random_contacts


def median_time(fn, repeats: int, min_seconds: float = 0.2) -> float:
    fn()
    times = []
    start = time.perf_counter()
    while len(times) < repeats or (time.perf_counter() - start < min_seconds and len(times) < 200):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def numpy_baseline(array, taxels, force, point, sigma, eps, lam, frames: int):
    pos, nrm = array.positions_np, array.normals_np
    t_np, f_np, p_np = taxels.double().numpy(), force.double().numpy(), point.double().numpy()
    fwd = median_time(lambda: [paper_taxels_to_cop(t_np[k], pos, nrm, sigma, eps, lam, array.pitch)
                               for k in range(frames)], 3) / frames
    inv = median_time(lambda: [paper_cop_to_taxels(f_np[k], p_np[k], pos, nrm, sigma, array.pitch)
                               for k in range(frames)], 3) / frames
    return 1.0 / fwd, 1.0 / inv


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--quick", action="store_true", help="batch sizes 1, 256, 4096 only")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    batches = [1, 256, 4096] if args.quick else [1, 16, 256, 4096, 65536]
    g = torch.Generator().manual_seed(0)
    print(f"torch {torch.__version__}, {args.threads} thread(s), float32; frames/s (× numpy per-frame loop)")
    print(f"{'array':10s} {'method':8s} {'batch':>6s} {'forward':>22s} {'inverse':>22s}")
    for name, array in (("patch4x4", xela.patch4x4()), ("fingertip", xela.fingertip())):
        base_model = CoPModel(array)
        sigma, lam = float(base_model.sigma.detach()), float(base_model.lam.detach())
        f_all, p_all = random_contacts(array, 4096, g, dtype=torch.float32)
        with torch.no_grad():
            t_all = base_model.cop_to_taxels(f_all, p_all)
        np_fwd, np_inv = numpy_baseline(array, t_all, f_all, p_all, sigma, base_model.eps, lam, 200)
        print(f"{name:10s} {'numpy':8s} {1:6d} {np_fwd:14.3g} (1.00×) {np_inv:14.3g} (1.00×)")
        for method in ("paper", "refined"):
            model = CoPModel(array, method=method)
            for batch in batches:
                if method == "refined" and batch > 4096:
                    continue
                reps = (batch + 4095) // 4096
                taxels = t_all.repeat(reps, 1, 1)[:batch]
                force, point = f_all.repeat(reps, 1)[:batch], p_all.repeat(reps, 1)[:batch]
                with torch.no_grad():
                    fwd = batch / median_time(lambda: model.taxels_to_cop(taxels), 5)
                    inv = batch / median_time(lambda: model.cop_to_taxels(force, point), 5)
                print(f"{name:10s} {method:8s} {batch:6d} {fwd:14.3g} ({fwd / np_fwd:6.0f}×) "
                      f"{inv:14.3g} ({inv / np_inv:6.0f}×)")
    hand = xela.allegro_right()
    frame = [0.005 * torch.randn(a.num_taxels, 3, generator=g) for a in hand.values()]
    frame[3] = frame[3] + hand["index_tip"].normals[10].float()
    for method in ("paper", "refined"):
        multi = MultiCoPModel(hand, method=method, normal_only=True)
        with torch.no_grad():
            ms = median_time(lambda: multi.taxels_to_cop(frame), 50) * 1e3
        per_module = [CoPModel(a, method=method, normal_only=True) for a in hand.values()]
        with torch.no_grad():
            ms_loop = median_time(lambda: [m.taxels_to_cop(f) for m, f in zip(per_module, frame)], 20) * 1e3
        print(f"whole hand, 18 modules, {method:7s}: {ms:.3f} ms per frame batched by module type "
              f"({ms_loop:.3f} ms as 18 separate calls, {ms_loop / ms:.1f}×)")


if __name__ == "__main__":
    main()
