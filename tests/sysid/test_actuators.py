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


def test_balance_task_runs_with_the_identified_actuators(tmp_path):
    """`tasks.make` loads the actuators.yaml identified for its gains as the nominal model:
    the compiled model and the randomization centre carry the identified per-joint values."""
    pytest.importorskip("mujoco")
    from copskin import tasks
    from copskin.robot.dynamics import joint_dof_ids

    ident = HandDynamics(kp=np.linspace(5.0, 7.0, 16), kv=np.full(16, 0.2), frictionloss=np.full(16, 0.03))
    save_actuators(tmp_path / "balancing.yaml", ActuatorFile(6.0, 0.15, ident, (), ("kp", "kv", "frictionloss"), 0.005))
    env = tasks.make("balance", num_envs=2, obs="cop", seed=0, actuators=str(tmp_path), randomize=False)
    assert env.actuator_source == tmp_path / "balancing.yaml"
    act, dof = joint_dof_ids(env.model)
    assert np.allclose(env.model.actuator_gainprm[act, 0], np.linspace(5.0, 7.0, 16))
    assert np.allclose(env.model.dof_frictionloss[dof], 0.03)
    assert np.allclose(env.kp_nominal.numpy(), np.linspace(5.0, 7.0, 16))
    (tmp_path / "empty").mkdir()
    nominal = tasks.make("balance", num_envs=2, obs="cop", seed=0, actuators=str(tmp_path / "empty"), randomize=False)
    assert nominal.actuator_source is None and np.allclose(nominal.model.actuator_gainprm[act, 0], 6.0)
