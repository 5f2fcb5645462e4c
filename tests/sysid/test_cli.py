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


def test_hidden_command_delay_rejected_then_fitted(tmp_path, capsys):
    """``sysid simulate --command-delay``: a fit that ignores the hidden 10 ms delay exits 3 with
    the nominal parameters written (status 'rejected'); ``--fit-delay`` finds the 10 ms, exits 0
    and writes the parameters with their Cramér-Rao error bars."""
    import yaml

    from .conftest import SHORT

    cfg, plan, rec = tmp_path / "probe.yaml", tmp_path / "plan.h5", tmp_path / "rec.h5"
    cfg.write_text(yaml.safe_dump(SHORT))
    assert main(["sysid", "probe", "--out", str(plan), "--joints", "index_1", "--kinds", "step,ramp",
                 "--config", str(cfg)]) == 0
    assert main(["sysid", "simulate", str(plan), "--out", str(rec), "--seed", "3", "--command-delay", "0.01"]) == 0
    truth = load_actuators(tmp_path / "rec.truth.yaml")
    assert truth.fit["command_delay_s"] == 0.01
    bad, good = tmp_path / "bad.yaml", tmp_path / "good.yaml"
    assert main(["sysid", "fit", str(rec), "--budget", "40", "--threads", "2", "--out", str(bad)]) == 3
    assert "fit rejected" in capsys.readouterr().err
    act = load_actuators(bad)
    assert act.fit["status"] == "rejected" and np.all(act.dynamics.per_joint()["kp"] == 3.0)
    assert main(["sysid", "fit", str(rec), "--budget", "30", "--threads", "2", "--fit-delay", "0.015",
                 "--out", str(good), "--truth", str(tmp_path / "rec.truth.yaml")]) == 0
    act = load_actuators(good)
    assert act.fit["status"] == "accepted" and abs(act.fit["command_delay_s"] - 0.01) < 1e-9
    assert [round(d, 3) for d, _ in act.fit["delay_scan"]] == [0.0, 0.005, 0.01, 0.015]
    i = 1
    for name in ("kp", "kv"):
        err = act.dynamics.per_joint()[name][i] / truth.dynamics.per_joint()[name][i] - 1
        sd = act.fit["std_pct"][name][0] / 100
        assert 0 < sd < 0.05 and abs(err) < max(4 * sd, 0.01), (name, err, sd)
