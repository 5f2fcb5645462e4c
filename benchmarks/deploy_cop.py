"""Cost of the deploy observation's taxels → CoP step per tick: paper vs refined estimator.

``copskin deploy`` (and ``copskin eval --world emulator``) builds the policy's contact encoding
from the four fingertips' taxels each tick (:class:`copskin.hardware.policy.ObservationBuilder`:
contact gate, ``taxels_to_cop``, normal projection, encoding). This times that step alone on
balance-like readings — ``cop_to_taxels`` of a 1–3 N press at the tip's end (the balance plate's
contacts, 35.7 mm along the tip) on three fingertips plus 5 mN per-axis noise — for
``--cop-method paper|refined`` × ``--cop-normal estimate|surface``, alternating the four in
``--repeats`` rounds of ``--ticks`` ticks in one process, with one torch thread (as ``copskin
deploy`` sets) and, for contrast, ``--threads`` (default 2, torch's default on 2 cores). Prints
the median and p90 per tick and each one's median over the paper/estimate baseline's at one
thread.

    PYTHONPATH=. python benchmarks/deploy_cop.py [--ticks 200] [--repeats 3]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import torch

TIPS = ("index_tip", "middle_tip", "ring_tip", "thumb_tip")


def readings(n: int, seed: int = 0) -> list[dict[str, np.ndarray]]:
    """``n`` ticks of sensor-frame taxel forces ``{tip: (30, 3)}`` (see the module docstring)."""
    from copskin.tactile.cop import CoPModel
    from copskin.tactile.xela import allegro_right

    arrays = allegro_right()
    rng = np.random.default_rng(seed)
    out = []
    models = {m: CoPModel(arrays[m]) for m in TIPS}
    for _ in range(n):
        tick = {}
        for m in TIPS:
            f = np.zeros((arrays[m].num_taxels, 3))
            if m != "thumb_tip":  # the thumb props the plate with its unsensed back
                p = torch.tensor([rng.uniform(-3e-3, 3e-3), 35.7e-3, rng.uniform(14e-3, 17e-3)], dtype=torch.float64)
                force = torch.tensor([0.0, -0.3, -rng.uniform(1.0, 3.0)], dtype=torch.float64)
                with torch.no_grad():
                    f = models[m].cop_to_taxels(force, p).numpy()
            tick[m] = f + 0.005 * rng.standard_normal(f.shape)
        out.append(tick)
    return out


def sidecar() -> dict:
    from copskin.robot.hand_data import JOINT_NAMES
    from copskin.tactile.representations import layout
    from copskin.tactile.xela import allegro_right

    arrays = allegro_right()
    lay = ([f"q/{j}" for j in JOINT_NAMES] + [f"prev_action/{j}" for j in JOINT_NAMES]
           + layout("cop", TIPS, [arrays[m].num_taxels for m in TIPS]))
    return {"representation": "cop", "arch": "gru", "history": 1,
            "observation": {"modules": list(TIPS), "normal_only": True, "layout": lay}}


def main(argv=None) -> int:
    from copskin.hardware.policy import ObservationBuilder

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ticks", type=int, default=200)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--threads", type=int, default=2, help="the contrast's torch threads")
    a = ap.parse_args(argv)
    data = readings(a.ticks)
    conds = [("paper", "estimate", 1), ("paper", "surface", 1), ("refined", "estimate", 1), ("refined", "surface", 1),
             ("paper", "estimate", a.threads), ("refined", "surface", a.threads)]
    builders = {c: ObservationBuilder(sidecar(), cop_method=c[0], cop_normal=c[1]) for c in conds}
    times: dict = {c: [] for c in conds}
    for _ in range(a.repeats):
        for c in conds:
            torch.set_num_threads(c[2])
            b = builders[c]
            b.reset()
            for tick in data[:5]:
                b.contact(tick)
            for tick in data:
                t0 = time.perf_counter()
                b.contact(tick)
                times[c].append(time.perf_counter() - t0)
    base = statistics.median(times[conds[0]])
    print(f"{a.ticks} ticks x {a.repeats} rounds, 4 fingertips (3 loaded)")
    print("| --cop-method | --cop-normal | torch threads | median (ms) | p90 (ms) | median / paper-estimate, 1 thread |")
    print("|---|---|---:|---:|---:|---:|")
    for c in conds:
        t = np.array(times[c]) * 1e3
        print(f"| {c[0]} | {c[1]} | {c[2]} | {np.median(t):.2f} | {np.percentile(t, 90):.2f} | "
              f"{np.median(t) / (base * 1e3):.1f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
