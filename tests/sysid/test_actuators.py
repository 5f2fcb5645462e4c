import numpy as np
import pytest

from copskin.robot.dynamics import HandDynamics
from copskin.sysid.actuators import (ENV_VAR, ActuatorFile, dynamics_for_gains, find_actuator_file, load_actuators,
                                     save_actuators)


def _file(kp, kv, scale=1.0):
    dyn = HandDynamics(kp=np.linspace(1, 2, 16) * kp * scale, kv=kv * 1.3, frictionloss=np.full(16, 0.02))
    return ActuatorFile(kp, kv, dyn, ("index_0",), ("kp", "kv", "frictionloss"), 0.005, {"method": "lsq"})


def test_round_trip(tmp_path):
    a = _file(3.0, 0.1)
    save_actuators(tmp_path / "a.yaml", a)
    b = load_actuators(tmp_path / "a.yaml")
    assert (b.kp, b.kv, b.joints, b.parameters, b.timestep) == (3.0, 0.1, a.joints, a.parameters, 0.005)
    for k, v in a.dynamics.per_joint().items():
        assert np.array_equal(b.dynamics.per_joint()[k], v)
    assert b.fit["method"] == "lsq"


def test_task_gets_the_file_for_its_gains(tmp_path, monkeypatch):
    save_actuators(tmp_path / "insertion.yaml", _file(3.0, 0.1))
    save_actuators(tmp_path / "balancing.yaml", _file(6.0, 0.15))
    (tmp_path / "other.yaml").write_text("some: config\n")
    dyn, src = dynamics_for_gains(6.0, 0.15, paths=tmp_path)
    assert src.name == "balancing.yaml" and dyn.per_joint()["kp"][-1] == pytest.approx(12.0)
    dyn, src = dynamics_for_gains(3.0, 0.1, paths=[tmp_path])
    assert src.name == "insertion.yaml"
    dyn, src = dynamics_for_gains(4.0, 0.1, paths=tmp_path)  # no file for these gains: nominal
    assert src is None and dyn.per_joint()["kp"].tolist() == [4.0] * 16 and dyn.kv == 0.1
    monkeypatch.setenv(ENV_VAR, str(tmp_path / "balancing.yaml"))
    assert find_actuator_file(6.0, 0.15) == tmp_path / "balancing.yaml"
    with pytest.warns(UserWarning, match="not kp=3.0"):
        assert find_actuator_file(3.0, 0.1) is None
    monkeypatch.delenv(ENV_VAR)
    assert dynamics_for_gains(3.0, 0.1)[1] is None


def test_bad_files_raise(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text("schema: copskin.actuators/1\ngains: {kp: 3.0}\ndynamics: {}\n")
    with pytest.raises(ValueError, match="gains"):
        load_actuators(p)
    p.write_text("schema: copskin.actuators/1\ngains: {kp: 3.0, kv: 0.1}\ndynamics: {kp: [1, 2]}\n")
    with pytest.raises(ValueError, match="kp: expected a scalar or 16 values"):
        load_actuators(p)
    with pytest.raises(ValueError, match="16 values"):  # a broken actuator file is not skipped
        find_actuator_file(3.0, 0.1, paths=tmp_path)
    p.write_text("some: config\n")
    with pytest.raises(ValueError, match="not an actuator file"):
        find_actuator_file(3.0, 0.1, paths=p)
    with pytest.raises(ValueError, match="neither"):
        find_actuator_file(3.0, 0.1, paths=tmp_path / "missing")
