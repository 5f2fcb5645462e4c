"""Write the emulated real world's true taxel rotations of the four fingertips, one
``copskin.taxel_rotations/1`` file per module (``OUT/<module>.truth.yaml``): the files
``copskin calibrate collect --world emulator`` writes next to its recording
(``tests/hardware/test_world_calibration.py``), for the modules whose collect does not run
(thumb_tip at the default pose). Input of ``copskin calibrate apply`` in
experiments/world_calibration_eval.sh (the "true rotations" diagnostic).

    PYTHONPATH=. python experiments/world_true_rotations.py OUT [--world-config real.yaml]
        [--gains-only FILE]

``--gains-only FILE`` also writes the world's true client calibration (offsets, gains, drift,
dead taxels) with the *nominal* rotations, a ``--world-calibration`` file: the "truth" row
without its rotations.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from copskin.calibration.calibfile import save_calibration
from copskin.hardware.world import WorldSkin
from copskin.hardware.world_config import WorldConfig, default_world_path

TIPS = ("index_tip", "middle_tip", "ring_tip", "thumb_tip")


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("out")
    p.add_argument("--world-config", default=None)
    p.add_argument("--gains-only", default=None, metavar="FILE",
                   help="also write the true calibration with the nominal rotations here")
    args = p.parse_args(argv)
    path = args.world_config or default_world_path()
    cal = WorldSkin.true_calibration(WorldConfig.load(path))
    Path(args.out).mkdir(parents=True, exist_ok=True)
    for m in TIPS:
        f = save_calibration(Path(args.out) / f"{m}.truth.yaml", m, cal.rotations[cal.layout.slice(m)],
                             extra={"kind": "the emulated world's true rotations", "world": str(path)})
        print(f"wrote {f}")
    if args.gains_only:
        from copskin.hardware.calibration import XelaCalibration

        cal.with_rotations(XelaCalibration.nominal_for(cal.layout).rotations).save(args.gains_only)
        print(f"wrote {args.gains_only}")


if __name__ == "__main__":
    main()
