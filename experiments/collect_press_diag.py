"""Why presses on thumb_tip are rejected at collect's default pose: per press, the reasons."""
import math, sys, numpy as np, torch, mujoco
from copskin.calibration.collect import CollectConfig, collect_spec, _plan, _simulate
from copskin.robot.allegro import compile_model
from copskin.robot.hand_data import JOINT_NAMES, MODULE_PLACEMENTS
from copskin.calibration.dataset import finger_joints, finger_of_module
from copskin.tactile.xela import allegro_right

module = sys.argv[1] if len(sys.argv) > 1 else "thumb_tip"
pose = tuple(float(v) for v in sys.argv[2].split(",")) if len(sys.argv) > 2 else (0.0, 0.3, 0.3, 0.3)
n = int(sys.argv[3]) if len(sys.argv) > 3 else 200
cfg = CollectConfig(module=module, pose=pose)
model = compile_model(collect_spec(cfg))
fj = finger_joints(finger_of_module(module))
for j, v in zip(fj, pose):
    jid = model.joint(j).id
    print(f"{j}: target {v:+.3f}, range [{model.jnt_range[jid][0]:+.3f}, {model.jnt_range[jid][1]:+.3f}], limited {model.jnt_limited[jid]}")
data = mujoco.MjData(model)
for j, v in zip(fj, pose):
    data.qpos[model.jnt_qposadr[model.joint(j).id]] = v
mujoco.mj_kinematics(model, data)
site = model.site(f"module/{module}").id
R_ws, o_ws = data.site_xmat[site].reshape(3, 3).copy(), data.site_xpos[site].copy()
arr = allegro_right()[module]
g = torch.Generator().manual_seed(0)
p_s, n_s, f_s = _plan(cfg, arr, n, g)
nw = n_s @ R_ws.T
print("module origin (world)", np.round(o_ws, 4), " mean inward normal (world)", np.round(nw.mean(0), 3),
      " gravity -z; probe pushes along the inward normal")
q, tau, sd, speed = _simulate(cfg, model, pose, o_ws + p_s @ R_ws.T, nw, f_s @ R_ws.T, np.ones(n, bool))
sadr = model.sensor_adr[model.sensor(f"contact/{module}").id]
padr = model.sensor_adr[model.sensor("contact/probe_hand").id]
found = sd[:, sadr] > 0
f_w = sd[:, sadr + 1:sadr + 4]
f_all = sd[:, padr + 1:padr + 4]
other = np.linalg.norm(f_all - f_w, axis=1) >= 1e-4 * np.maximum(1, np.linalg.norm(f_all, axis=1))
slow = speed < 1e-3
ok = found & ~other & slow
print(f"{n} presses: accepted {ok.sum()} ({ok.mean():.1%}); not on the module {(~found).sum()}, touching other parts "
      f"{(found & other).sum()}, moving (speed >= 1e-3 m/s) {(found & ~other & ~slow).sum()}")
dq = q - np.asarray(pose)
print("joint deviation from target at the end (rad): median |dq| per joint", np.round(np.median(np.abs(dq), 0), 4),
      " max", np.round(np.abs(dq).max(0), 4))
print("speed of probe: median", np.median(speed), "p90", np.percentile(speed, 90))
print("actuator torque (N·m) median per joint", np.round(np.median(tau, 0), 3))
