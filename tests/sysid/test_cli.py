import numpy as np

from copskin.cli import main
from copskin.sysid.actuators import dynamics_for_gains, load_actuators
from copskin.sysid.recording import read_recording


def test_probe_simulate_fit(tmp_path):
    plan, rec, out = tmp_path / "plan.h5", tmp_path / "rec.h5", tmp_path / "actuators.yaml"
    assert main(["sysid", "probe", "--out", str(plan), "--joints", "index_2", "--kinds", "step,ramp",
                 "--kp", "6.0", "--kv", "0.15"]) == 0
    p = read_recording(plan, require_q=False)
    assert p.probed_joints() == ("index_2",) and (p.kp, p.kv) == (6.0, 0.15)
    assert main(["sysid", "simulate", str(plan), "--out", str(rec), "--noise", "0.0005"]) == 0
    assert main(["sysid", "fit", str(rec), "--method", "lsq", "--budget", "60", "--out", str(out),
                 "--truth", str(tmp_path / "rec.truth.yaml"), "--threads", "2"]) == 0
    act = load_actuators(out)
    truth = load_actuators(tmp_path / "rec.truth.yaml")
    assert (act.kp, act.kv, act.joints) == (6.0, 0.15, ("index_2",))
    i = 2
    assert abs(act.dynamics.per_joint()["kp"][i] / truth.dynamics.per_joint()["kp"][i] - 1) < 0.05
    assert act.fit["rms_after_mrad"] < act.fit["rms_before_mrad"]
    # joints not identified keep the nominal model for these gains
    assert np.all(np.delete(act.dynamics.per_joint()["kp"], i) == 6.0)
    dyn, src = dynamics_for_gains(6.0, 0.15, paths=tmp_path)
    assert src == out
    assert main(["sysid", "fit", str(tmp_path / "missing.h5"), "--out", str(out)]) == 2
