"""``copskin calibrate gains DATA --skin SKIN --out FILE``: per-axis taxel gains from a calibration recording.

The bring-up step before the orientation fit (issue 18): ``copskin hw check`` leaves every gain at
the nominal 700 counts/N, and a skin whose axes differ in sensitivity reads a per-axis scaling of
the force that no rotation absorbs, so the torque-based orientation fit rejects every candidate
(docs/world.md). This action fits each live taxel's per-axis gains, relative to each other, from
the recording's readings (:mod:`copskin.calibration.axis_gains`: in a contact frame every taxel
reads a scaled copy of the load, so a taxel whose readings tilt away from its neighbours' consensus
in a way a rotation cannot explain has unequal axis gains), judges them on held-out frames against
the same fit without gains, and writes ``SKIN`` — the client file the recording was made with —
with the module's gains multiplied by them, everything else unchanged (each taxel's overall
sensitivity stays as it was: the readings cannot give it). Then collect again with the client on
the new file and fit the rotations; a second round, ``--rotations`` that fit's file, fits the gains
with the torque-fitted rotations held fixed (the readings alone pin the rotations to ≈ 3°, and the
gains' error follows theirs: on the world's index tip 2.5 % RMS from the readings alone, 1.7 % with
the first round's fitted rotations, 0.5 % with the true ones).

Exit 3 and **no file** when the gains are rejected (they do not explain unseen readings better
than unit gains by more than ``--min-gain``, or leave [0.5, 2]): the readings' model does not hold,
and the file would not be better than the one the recording was made with.
"""

from __future__ import annotations

import sys

import numpy as np

from copskin.errors import UsageError, input_file, output_file, positive_float, positive_int, user_input

__all__ = ["add_gains_arguments", "gains", "REJECTED_EXIT"]

REJECTED_EXIT = 3


def add_gains_arguments(sub) -> None:
    p = sub.add_parser("gains", help="per-axis taxel gains from a calibration recording, into the client's file")
    p.add_argument("data", metavar="DATA", help="calibration recording (HDF5) made with the client on SKIN")
    p.add_argument("--skin", required=True, metavar="SKIN.yaml",
                   help="the client calibration file the recording was made with (copskin hw check --out); its "
                        "masked taxels of the module are left out (dead)")
    p.add_argument("--out", required=True, help="the calibration YAML to write (SKIN with the module's gains fitted)")
    p.add_argument("--folds", type=positive_int, default=4, help="cross-validation folds over the contact frames")
    p.add_argument("--min-gain", type=positive_float, default=0.05,
                   help="accept when the gains lower the held-out cross-direction residual by more than this "
                        "fraction (default 0.05)")
    p.add_argument("--contact-threshold", type=positive_float, default=0.05, help="as calibrate fit (N)")
    p.add_argument("--rotations", default=None, metavar="ROT.yaml",
                   help="the module's rotations from an accepted calibrate fit (copskin.taxel_rotations/1): held "
                        "fixed, only the gains fitted (a second round: the readings alone pin the rotations to "
                        "about 3 degrees, the torque fit to about 0.2, and the gains follow them)")
    p.add_argument("--rescaled", default=None, metavar="OUT.h5",
                   help="also write DATA with the fitted gains applied to its readings (what the client on --out would "
                        "have read: the decoder is linear), to fit the rotations without collecting again")
    p.add_argument("--truth", default=None, metavar="CAL.yaml",
                   help="a client calibration file with the true gains (the emulated world's: evaluation only), "
                        "to report the gain errors against")


def gains(args) -> int:
    import yaml
    from rich.console import Console

    from copskin.calibration.axis_gains import axis_gains_heldout
    from copskin.calibration.dataset import load_recording
    from copskin.calibration.problem import prepare
    from copskin.hardware.calibration import XelaCalibration

    input_file(args.data, "DATA")
    with user_input("DATA"):
        rec = load_recording(args.data)
    input_file(args.skin, "--skin")
    with user_input(f"--skin {args.skin}", (ValueError, KeyError, TypeError, yaml.YAMLError)):
        cal = XelaCalibration.load(args.skin)
    if rec.module not in cal.layout.names:
        raise UsageError(f"--skin {args.skin}: its layout has no module {rec.module!r} (DATA {args.data})")
    out = output_file(args.out, "--out")
    rescaled = output_file(args.rescaled, "--rescaled") if args.rescaled else None
    truth = None
    if args.truth:
        input_file(args.truth, "--truth")
        with user_input(f"--truth {args.truth}", (ValueError, KeyError, TypeError, yaml.YAMLError)):
            truth = XelaCalibration.load(args.truth)
    rot = None
    if args.rotations:
        from copskin.calibration.calibfile import load_calibration

        input_file(args.rotations, "--rotations")
        with user_input(f"--rotations {args.rotations}", (ValueError, KeyError, TypeError, yaml.YAMLError)):
            d = load_calibration(args.rotations)
        if d["module"] != rec.module:
            raise UsageError(f"--rotations {args.rotations}: rotations of {d['module']}, but DATA {args.data} is "
                             f"{rec.module}")
        if d.get("status") == "rejected":
            raise UsageError(f"--rotations {args.rotations}: calibrate fit rejected this fit (it holds the nominal "
                             f"rotations); use an accepted one")
        if d["rotations"].shape[0] != rec.num_taxels:
            raise UsageError(f"--rotations {args.rotations}: {d['rotations'].shape[0]} rotations for "
                             f"{rec.num_taxels} taxels")
        rot = d["rotations"]
    sl = cal.layout.slice(rec.module)
    dead = tuple(int(i) for i in np.nonzero(cal.masked[sl])[0])
    with user_input("DATA"):
        prob = prepare(rec, contact_threshold=args.contact_threshold, dead=dead)
    if args.folds < 2 or prob.num_samples < 2 * args.folds:
        raise UsageError(f"--folds {args.folds}: expected 2 <= folds <= {prob.num_samples // 2} "
                         f"(DATA {args.data} has {prob.num_samples} contact frames)")
    import torch

    torch.set_num_threads(1)
    res = axis_gains_heldout(prob, folds=args.folds, min_gain=args.min_gain, rotations=rot)
    console = Console()
    live = prob.live
    g = res.gains[live]
    console.print(f"{rec.module}: per-axis gains of {len(live)} live taxels"
                  + (f" (dead, left at 1: {list(dead)})" if dead else "")
                  + f" from {prob.num_samples} contact frames"
                  + (f", rotations fixed to {args.rotations}" if rot is not None else "")
                  + f": range {g.min():.3f}..{g.max():.3f}, "
                    f"RMS departure from 1 {100 * np.sqrt(((g - 1) ** 2).mean()):.1f} %")
    console.print(f"held-out ({args.folds} folds): {res.reason}")
    if truth is not None:
        gt = truth.gain[sl] / cal.gain[sl]  # what the client on SKIN reads, per axis, over the truth
        gt = gt / np.exp(np.log(gt).mean(1, keepdims=True))
        e1, e0 = 100 * (g / gt[live] - 1), 100 * (1 / gt[live] - 1)
        console.print(f"error against --truth's relative gains: fitted RMS {np.sqrt((e1 ** 2).mean()):.2f} % "
                      f"(max {np.abs(e1).max():.2f} %), unit gains {np.sqrt((e0 ** 2).mean()):.2f} % "
                      f"(max {np.abs(e0).max():.2f} %)")
    if not res.accepted:
        print(f"{args._prog}: error: gains rejected, no file written ({out}): {res.reason}", file=sys.stderr)
        return REJECTED_EXIT
    new_gain = cal.gain.copy()
    new_gain[sl] = cal.gain[sl] * res.gains  # readings = D × (SKIN's gain / true gain) · f: fold D into the gain
    XelaCalibration(**{**{k: getattr(cal, k) for k in cal.__dataclass_fields__}, "gain": new_gain}).save(out)
    console.print(f"wrote {out} ({args.skin} with {rec.module}'s per-axis gains fitted; each taxel's overall "
                  f"sensitivity as before)")
    if rescaled is not None:
        from copskin.calibration.dataset import save_recording

        attrs = {**rec.attrs, "gains_applied": str(out), "gains_from": str(args.data)}
        save_recording(rec.__class__(**{**rec.__dict__, "taxel_forces": rec.taxel_forces / res.gains[None],
                                        "attrs": attrs}), rescaled)
        console.print(f"wrote {rescaled} (DATA's readings with these gains: f / gain_ratio per taxel axis)")
    return 0
