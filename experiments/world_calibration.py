"""Taxel-orientation calibration on the emulated world's skin, against its true rotations
(issue 18 bring-up). Numbers in docs/world.md ("Bring-up on the world: orientation
calibration") come from this script.

For each variant, through ``copskin.cli.main`` exactly as typed (each command is printed):

    copskin calibrate collect --world emulator --module index_tip --samples N --hold H \
        --world-calibration C --out DIR/<variant>.h5
    copskin calibrate fit DIR/<variant>.h5 --truth DIR/<variant>.truth.yaml --out DIR/<variant>_rot.yaml

Variants (the world's skin is real.yaml's in all: elastic response with shear, every taxel
turned by 8°, noise 3.5 counts, temperature drift, 1 % dead taxels — none on index_tip):

* ``stiff_truth``: collect's frictionless stiff hold; the client given the world's true gains
  and drift coefficients (what is left: the response physics, shear, noise);
* ``stiff_nominal``: the same hold; the client with nominal gains (700 counts/N; the world's
  are ±20 % per axis) and no drift correction, as a bring-up has before calibration;
* ``stiff_nominal_nodrift``: the same on ``experiments/worlds/real_nodrift.yaml`` (real.yaml
  without the temperature drift: the same skin draw), so only the gains are nominal;
* ``world_truth``: the world's servos at the session's gains (kp 200 ×0.85, kv 2 ×1.3,
  friction loss 0.02 N·m) and the true client: the hold's friction alone;
* ``world_nominal``: those servos and the nominal client: the whole bring-up.

Reports the fit's exit code (0 accepted, 3 rejected), its held-out verdicts and the error
against the world's true rotations: of the written rotations, and (rejected) of the rejected
candidates' cross-validation fold fits.

Usage: ``PYTHONPATH=. python experiments/world_calibration.py [--samples 2400] [--variants ...]
[--out experiments/results] [--work /tmp/world_calibration]`` (writes ``OUT/world_calibration.json``,
keeping the variants of earlier runs that this one does not repeat).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import yaml

VARIANTS = {"stiff_truth": ("stiff", "truth", None), "stiff_nominal": ("stiff", "nominal", None),
            "stiff_nominal_nodrift": ("stiff", "nominal", "experiments/worlds/real_nodrift.yaml"),
            "world_truth": ("world", "truth", None), "world_nominal": ("world", "nominal", None)}


def _run(argv: list[str]) -> tuple[int, float]:
    from copskin.cli import main

    print("$ copskin " + " ".join(argv), flush=True)
    t0 = time.perf_counter()
    rc = main(argv)
    dt = time.perf_counter() - t0
    print(f"  -> exit {rc} ({dt:.1f} s)", flush=True)
    return rc, dt


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--samples", default="2400")
    ap.add_argument("--module", default="index_tip")
    ap.add_argument("--variants", nargs="*", default=list(VARIANTS), choices=list(VARIANTS))
    ap.add_argument("--out", default="experiments/results")
    ap.add_argument("--work", default="/tmp/world_calibration")
    args = ap.parse_args()
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    path = Path(args.out) / "world_calibration.json"
    out = json.loads(path.read_text())["variants"] if path.is_file() else {}
    for v in args.variants:
        hold, cal, wcfg = VARIANTS[v]
        data, rot = work / f"{v}.h5", work / f"{v}_rot.yaml"
        rc_c, t_c = _run(["calibrate", "collect", "--world", "emulator", "--module", args.module, "--samples",
                          args.samples, "--hold", hold, "--world-calibration", cal, "--out", str(data)]
                         + (["--world-config", wcfg] if wcfg else []))
        rc_f, t_f = _run(["calibrate", "fit", str(data), "--truth", str(data.with_suffix(".truth.yaml")),
                          "--out", str(rot)])
        doc = yaml.safe_load(rot.read_text())
        truth = yaml.safe_load(data.with_suffix(".truth.yaml").read_text())
        out[v] = {"hold": hold, "client_calibration": cal, "world_config": wcfg or "real.yaml", "collect": {"exit": rc_c, "seconds": t_c},
                  "fit": {"exit": rc_f, "seconds": t_f}, "status": doc.get("status"),
                  "errors_deg": doc.get("errors_deg"), "validation": doc.get("validation"),
                  "rejected": doc.get("rejected"), "world_collect": truth.get("world_collect")}
        Path(args.out).mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps({"samples": int(args.samples), "module": args.module, "variants": out},
                                   indent=1, default=str))
        print(f"wrote {path}", flush=True)


if __name__ == "__main__":
    main()
