"""Per-axis gain calibration on the emulated world's skin (issue 18): collect a module through the
world with the bring-up's client (hw check's skin.yaml: nominal gains), fit the per-axis gains from
the recording's readings (copskin.calibration.axis_gains), and compare with the world's true gains
(normalised per taxel to a geometric mean of 1, as the fit is). Usage:

    PYTHONPATH=. python experiments/world_axis_gains.py DATA.h5 [--skin skin.yaml] [--client truth|nominal|skin]
"""
import argparse, json, sys
import numpy as np
import torch

from copskin.calibration.axis_gains import axis_gains_heldout
from copskin.calibration.dataset import load_recording
from copskin.calibration.problem import prepare
from copskin.calibration.orientation import orientation_errors_deg
from copskin.hardware.calibration import XelaCalibration
from copskin.hardware.world import WorldSkin
from copskin.hardware.world_config import WorldConfig, default_world_path

p = argparse.ArgumentParser()
p.add_argument("data")
p.add_argument("--skin", default=None)
p.add_argument("--client", default="skin", choices=("skin", "truth"), help="the client's gains the recording was made with")
p.add_argument("--out", default=None)
a = p.parse_args()
torch.set_num_threads(1)
rec = load_recording(a.data)
dead = ()
if a.skin:
    cal = XelaCalibration.load(a.skin)
    dead = tuple(int(i) for i in np.nonzero(cal.masked[cal.layout.slice(rec.module)])[0])
prob = prepare(rec, dead=dead)
res = axis_gains_heldout(prob)
w = WorldConfig.load(default_world_path())
truth = WorldSkin.true_calibration(w)
sl = truth.layout.slice(rec.module)
g_true = truth.gain[sl] / (700.0 if a.client == "skin" else truth.gain[sl])
g_true = g_true / np.exp(np.log(g_true).mean(1, keepdims=True))
live = prob.live
err = (res.gains[live] / g_true[live] - 1.0) * 100
err0 = (1.0 / g_true[live] - 1.0) * 100
rot_truth = truth.rotations[sl]
out = {"data": a.data, "module": rec.module, "dead": list(dead), **res.summary(), "folds": res.folds,
       "gain_error_pct": {"fitted_rms": float(np.sqrt((err ** 2).mean())), "fitted_max": float(np.abs(err).max()),
                          "unit_rms": float(np.sqrt((err0 ** 2).mean())), "unit_max": float(np.abs(err0).max())},
       "readings_rotation_error_deg_median": float(np.median(orientation_errors_deg(res.rotations[live], rot_truth[live]))),
       "taxel_frames_min": int(res.taxel_frames[live].min())}
print(json.dumps(out, indent=1))
if a.out:
    json.dump(out, open(a.out, "w"), indent=1)
