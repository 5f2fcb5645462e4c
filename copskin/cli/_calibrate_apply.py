"""``copskin calibrate apply SKIN ROTATIONS... --out FILE``: the fitted rotations into the client's file.

The bring-up makes two kinds of file: ``copskin hw check --out skin.yaml`` writes the client's
calibration (``copskin.xela_calibration/1``: offsets, signs, dead taxels, nominal gains and
rotations), ``copskin calibrate fit --out rot.yaml`` one module's taxel rotations
(``copskin.taxel_rotations/1``). This action writes ``SKIN`` with the rotations of each
``ROTATIONS`` file in place of its module's (:meth:`XelaCalibration.with_module_rotations`),
everything else unchanged: the file ``copskin deploy --calibration`` and ``copskin eval --world
emulator --world-calibration`` read.

A rotations file whose ``status`` is ``rejected`` (``calibrate fit`` exited 3: no mapping explained
the held-out torques, the nominal rotations were kept) is refused unless ``--allow-rejected``,
as :func:`copskin.calibration.calibfile.apply_calibration` refuses it; so is a module given twice,
a module the skin file's layout lacks, or a rotation count that is not the module's.
"""

from __future__ import annotations

import numpy as np

from copskin.errors import UsageError, input_file, output_file, user_input

__all__ = ["add_apply_arguments", "apply"]


def add_apply_arguments(sub) -> None:
    p = sub.add_parser("apply", help="put calibrate fit's rotations into a client calibration file (hw check's)")
    p.add_argument("skin", metavar="SKIN", help="client calibration YAML (copskin.xela_calibration/1, e.g. "
                                                "copskin hw check --out)")
    p.add_argument("rotations", metavar="ROTATIONS", nargs="+",
                   help="rotations YAML of one module each (copskin.taxel_rotations/1, copskin calibrate fit --out)")
    p.add_argument("--out", required=True, help="the calibration YAML to write (may be SKIN itself)")
    p.add_argument("--allow-rejected", action="store_true",
                   help="also apply a rotations file that calibrate fit rejected (it holds the nominal rotations)")


def _angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Per-taxel angle of ``a_iᵀ b_i`` (deg)."""
    c = (np.einsum("nij,nij->n", a, b) - 1.0) / 2.0
    return np.degrees(np.arccos(np.clip(c, -1.0, 1.0)))


def apply(args) -> int:
    import yaml

    from copskin.calibration.calibfile import load_calibration
    from copskin.hardware.calibration import XelaCalibration

    input_file(args.skin, "SKIN")
    with user_input(f"SKIN {args.skin}", (ValueError, KeyError, TypeError, yaml.YAMLError)):
        cal = XelaCalibration.load(args.skin)
    docs, seen = {}, {}
    for path in args.rotations:
        input_file(path, "ROTATIONS")
        with user_input(f"ROTATIONS {path}", (ValueError, TypeError, yaml.YAMLError)):
            d = load_calibration(path)
        m = d["module"]
        if m in seen:
            raise UsageError(f"ROTATIONS {path}: module {m} is already given by {seen[m]}; one file per module")
        if m not in cal.layout.names:
            raise UsageError(f"ROTATIONS {path}: module {m!r} is not in SKIN {args.skin}'s layout "
                             f"({', '.join(cal.layout.names)})")
        n = cal.layout.slice(m).stop - cal.layout.slice(m).start
        if d["rotations"].shape[0] != n:
            raise UsageError(f"ROTATIONS {path}: {d['rotations'].shape[0]} rotations, but module {m} has {n} taxels")
        if d.get("status") == "rejected" and not args.allow_rejected:
            raise UsageError(f"ROTATIONS {path}: calibrate fit rejected this calibration of {m} (it holds the "
                             f"nominal rotations): {d.get('rejected', 'no reason recorded')}; pass --allow-rejected "
                             f"to write them anyway")
        seen[m], docs[m] = path, d
    out = output_file(args.out, "--out")
    with user_input("ROTATIONS"):  # not proper rotations: the file's problem
        new = cal.with_module_rotations({m: d["rotations"] for m, d in docs.items()})
    new.save(out)
    for m, d in docs.items():
        sl = cal.layout.slice(m)
        turn = _angle_deg(cal.rotations[sl], new.rotations[sl])
        flagged = d.get("flagged") or []
        print(f"{m}: rotations from {seen[m]} (status {d.get('status', 'not recorded')}), turned from SKIN's by "
              f"{np.median(turn):.2f}° median, {turn.max():.2f}° max" + (f"; flagged taxels {flagged}" if flagged else ""))
    print(f"wrote {out}: SKIN {args.skin} with the rotations of {', '.join(docs)} (offsets, gains, signs, masks "
          f"unchanged{'; gains still nominal' if cal.nominal else ''})")
    return 0
