"""Reward and randomization tables (issue 20 item 1): defaults against the paper's Tables 6
and 7 as printed, dotted-key overrides, task.yaml round trips, and the default tables giving
bit-identical rewards and observations to the code before the tables (values recorded from
``main`` at 9057fac with the script in this module's ``_rollout``)."""

import math

import pytest
import torch

from copskin import tasks
from copskin.tasks.balance import BalanceConfig
from copskin.tasks.config import reward_rows
from copskin.tasks.insertion import InsertionConfig

pytest.importorskip("mujoco")


def _table(cfg):
    return {name: (row.weight, row.scale) for name, row in reward_rows(cfg.rewards)}


def test_balance_defaults_are_table_6_and_7():
    cfg = BalanceConfig()
    # Table 6, ball balancing: weights as printed (penalties signed), kernel scales of the expressions
    assert _table(cfg) == {"goal_distance": (1.0, 0.05), "plate_contact": (0.2, 0.0),
                           "ball_plate_velocity": (-1.0, 0.3), "plate_position": (-1.0, 0.15),
                           "plate_yaw": (-1.0, 0.5), "ball_fallen": (-200.0, None), "action_diff": (-1.0, 16.0)}
    r = cfg.randomization
    # Table 7, ball balancing (dynamic frictions; offsets as half-ranges, m and rad)
    assert r.ball_mass == (0.05, 0.25) and r.plate_mass == (0.035, 0.055)
    assert r.ball_friction == (0.0, 0.01) and r.plate_friction == (0.0, 0.01) and r.hand_friction == (1.8, 1.9)
    assert r.ball_offset == 0.05 and r.plate_offset == 0.005 and r.hand_tilt == 0.02 and r.joint_offset == 0.05
    assert r.kp_scale == (0.8, 1.2) and r.kv_scale == (0.7, 1.3)


def test_insertion_defaults_are_table_6_and_7():
    cfg = InsertionConfig()
    assert _table(cfg) == {"goal_distance": (1.0, 0.015), "goal_reached": (400.0, None), "good_contact": (0.25, 1.0),
                           "rotation_deviation": (-1.0, 0.6), "hand_pose_deviation": (-1.0, 0.2),
                           "yaw_alignment": (0.0, 0.2),  # not the paper's: a teacher's shaping term, off
                           "lost_grasp": (0.0, None)}    # not the paper's: a teacher's penalty, off
    r = cfg.randomization
    assert r.peg_mass == (0.03, 0.04)
    assert (r.peg_friction_static, r.peg_friction) == ((0.2, 0.4), (0.1, 0.2))
    assert (r.hole_friction_static, r.hole_friction) == ((0.3, 0.5), (0.1, 0.3))
    assert (r.hand_friction_static, r.hand_friction) == ((0.5, 0.7), (0.3, 0.5))
    assert r.peg_tilt == 0.2 and r.peg_yaw == (-math.pi, math.pi)
    assert r.hand_pos == 0.005 and r.hand_tilt == 0.02 and r.hand_dof == 0.05
    assert r.kp_scale == (0.8, 1.2) and r.kv_scale == (0.7, 1.3)


def test_dotted_and_plain_overrides_resolve():
    cfg = tasks.make_config("balance", 1, "cop", 0, **{"rewards.goal_distance.weight": 2, "ball_mass": [0.1, 0.1],
                                                        "randomization.hand_tilt": 0.01, "noise": False,
                                                        "observation.contact_delay": [0.05, 0.05]})
    assert cfg.rewards.goal_distance.weight == 2.0 and isinstance(cfg.rewards.goal_distance.weight, float)
    assert cfg.randomization.ball_mass == (0.1, 0.1) and cfg.randomization.hand_tilt == 0.01
    assert cfg.observation.noise.enabled is False and cfg.observation.contact_delay == (0.05, 0.05)
    assert cfg.rewards.plate_yaw.weight == -1.0  # the other rows keep their defaults


def test_bad_override_keys_name_the_valid_ones():
    with pytest.raises(ValueError, match=r"rewards has no field 'goal_dist'.*'goal_distance'"):
        tasks.make_config("balance", 1, **{"rewards.goal_dist.weight": 2.0})
    with pytest.raises(ValueError, match=r"rewards.goal_distance has no field 'wieght'.*'weight', 'scale'"):
        tasks.make_config("insertion", 1, **{"rewards.goal_distance.wieght": 2.0})
    with pytest.raises(ValueError, match=r"unknown option 'bal_mass'.*ball_mass"):
        tasks.make_config("balance", 1, bal_mass=(0.1, 0.2))
    with pytest.raises(ValueError, match=r"rewards.plate_yaw.scale: expected a finite kernel scale > 0, got 0.0"):
        tasks.make_config("balance", 1, **{"rewards.plate_yaw.scale": 0})
    with pytest.raises(ValueError, match=r"rewards.plate_contact.scale: expected a finite threshold >= 0"):
        tasks.make_config("balance", 1, **{"rewards.plate_contact.scale": -1.0})
    with pytest.raises(ValueError, match=r"rewards.ball_fallen.scale: this term has no scale"):
        tasks.make_config("balance", 1, **{"rewards.ball_fallen.scale": 1.0})
    with pytest.raises(ValueError, match=r"rewards.goal_reached.weight: expected a finite number"):
        tasks.make_config("insertion", 1, **{"rewards.goal_reached.weight": float("nan")})
    with pytest.raises(ValueError, match=r"randomization.ball_mass: expected 0 <= lo <= hi"):
        tasks.make_config("balance", 1, ball_mass=(0.3, 0.1))


def test_weight_and_scale_overrides_change_the_reward_as_expected():
    """Same seed, same actions: doubling goal_distance's weight adds ``dt · term`` to the reward;
    halving plate_yaw's scale changes that term to ``tanh(|yaw| / 0.25)``; the rest is the same."""
    a = torch.rand(3, 16, generator=torch.Generator().manual_seed(2)) * 2 - 1
    base = tasks.make("balance", 3, "cop", 4)
    _, r0, _, ex0 = base.step(a)
    over = tasks.make("balance", 3, "cop", 4, **{"rewards.goal_distance.weight": 2.0,
                                                 "rewards.plate_yaw.scale": 0.25})
    terms = {t.name: t.value for t in over.reward_terms()}  # the state after the step (read only)
    _, r1, _, ex1 = over.step(a)
    dt = base.control_dt
    from copskin.tasks.balance import _yaw_rel

    yaw = _yaw_rel(over.plate_quat()).abs()
    assert float(yaw.max()) > 1e-6  # the plate has turned: the yaw term is not trivially 0
    old_yaw, new_yaw = torch.tanh(yaw / 0.5), torch.tanh(yaw / 0.25)
    g = {t.name: t.value for t in over.reward_terms()}["goal_distance"]
    expected = r0.double() + dt * g - dt * (new_yaw - old_yaw)
    torch.testing.assert_close(r1.double(), expected, atol=1e-6, rtol=0)
    assert ex1["log"]["/reward/goal_distance"] == pytest.approx(2 * ex0["log"]["/reward/goal_distance"], rel=1e-12)
    assert ex1["log"]["/reward/ball_fallen"] == ex0["log"]["/reward/ball_fallen"]
    assert terms.keys() == {"goal_distance", "plate_contact", "ball_plate_velocity", "plate_position", "plate_yaw",
                            "ball_fallen", "action_diff"}


def test_task_yaml_round_trips_the_tables(tmp_path):
    cfg = tasks.make_config("insertion", 2, "vec", 1, shape="square",
                            **{"rewards.goal_reached.weight": 100, "rewards.good_contact.scale": 0.5,
                               "peg_mass": [0.035, 0.036], "randomization.kv_scale": [0.9, 1.0]})
    path = cfg.save(tmp_path / "task.yaml")
    text = path.read_text()
    assert "rewards:" in text and "goal_reached:" in text and "randomization:" in text
    back = InsertionConfig.load(path)
    assert back == cfg
    assert back.rewards.goal_reached.weight == 100.0 and back.rewards.good_contact.scale == 0.5
    assert back.randomization.peg_mass == (0.035, 0.036) and back.randomization.kv_scale == (0.9, 1.0)


def test_a_task_yaml_from_before_the_tables_loads(tmp_path):
    """A file with the flat fields of before (``ball_mass``, ``kp_scale`` at the top) loads into
    the tables."""
    import yaml

    p = tmp_path / "task.yaml"
    p.write_text(yaml.safe_dump({"class": "BalanceConfig", "num_envs": 4, "ball_mass": [0.1, 0.2],
                                 "kp_scale": [0.9, 1.1], "hand_tilt": 0.01}))
    cfg = BalanceConfig.load(p)
    assert cfg.num_envs == 4 and cfg.randomization.ball_mass == (0.1, 0.2)
    assert cfg.randomization.kp_scale == (0.9, 1.1) and cfg.randomization.hand_tilt == 0.01


def _rollout(name, n, steps, **kw):
    env = tasks.make(name, n, "cop", 5, **kw)
    g = torch.Generator().manual_seed(0)
    rs, osum = [], []
    for _ in range(steps):
        obs, r, _, _ = env.step(torch.rand(n, 16, generator=g) * 2 - 1)
        rs.append(r.tolist())
        osum.append(float(obs["critic"].double().sum()))
    return rs, osum


#: recorded from main (9057fac, before the tables) with _rollout("balance", 2, 30): the episodes
#: fall and reset (the −10 rewards), so the reset randomization is covered
BALANCE_R = [[0.02551259845495224, 0.024047967046499252], [0.0173971988260746, 0.018660768866539],
            [-0.018000103533267975, 0.024262934923171997], [-0.02340681292116642, 0.02617296762764454],
            [-0.04018176719546318, -0.005670637357980013], [-0.05981060117483139, -0.02609102986752987],
            [-0.07198458164930344, -0.029073256999254227], [-0.09958647936582565, -0.048783980309963226],
            [-10.105563163757324, -0.05668693408370018], [0.037841808050870895, -0.05871881917119026],
            [0.015797613188624382, -10.095614433288574], [-0.016886115074157715, 0.01862327568233013],
            [-0.01827721856534481, 0.017603658139705658], [-0.03437041491270065, 0.017274878919124603],
            [-0.04252275824546814, 0.012742217630147934], [-0.06079452857375145, 0.013293773867189884],
            [-0.05248790979385376, 0.010128496214747429], [-10.07485294342041, -0.010029514320194721],
            [0.04693363234400749, -0.031750909984111786], [0.030644284561276436, -0.038283176720142365],
            [0.020762266591191292, -0.05951425060629845], [0.023013049736618996, -0.06679119169712067],
            [0.0290767103433609, -0.06691646575927734], [0.003079816000536084, -0.08350685238838196],
            [-0.0059921639040112495, -0.10429119318723679], [-0.01945311203598976, -10.111085891723633],
            [-0.030313408002257347, 0.04030054062604904], [-0.024721084162592888, 0.025155052542686462],
            [-0.06249924376606941, 0.01236382033675909], [-0.0834125280380249, 0.01894267462193966]]
BALANCE_O = [17.885491923079826, 14.836454424570547, 13.38223043234757, 10.33968256454682, 11.392613285206608,
            12.37214814175968, 18.568134796310915, 16.490133202605648, 20.513575142249465, 23.84238817487494,
            19.106228551085223, 21.58962151739979, 13.70301313560958, 12.143143915382097, 16.781894576575723,
            20.62576019829794, 15.657301268467563, 15.351472702892352, 15.103136487262418, 14.21347044625145,
            12.7641859909927, 14.846855919258815, 14.192732430517935, 12.585090260050492, 14.747562492615543,
            15.507668774895137, 13.120242317294469, 12.882780554762576, 12.845136717986861,
            11.870879042384331]
#: _rollout("insertion", 2, 4, shape="all"), re-recorded when the yaw range became U(−π, π)
#: (the same distribution as U(0, 2π), other draws); identical with taxel_sites=True (sites do
#: not change the physics)
INSERTION_R = [[0.7155060768127441, 1.1445162296295166], [0.4549480080604553, 0.9001611471176147],
              [0.4380705654621124, 0.8997423648834229], [0.41698789596557617, 1.1307333707809448]]
INSERTION_O = [8.349676119556534, 7.339792310993289, 12.37238616051036, 6.492127054341836]


def test_default_tables_are_bit_identical_to_before():
    rs, osum = _rollout("balance", 2, 30)
    assert rs == BALANCE_R and osum == BALANCE_O
    # recorded with straight heads: chamfer=0 is the scene they came from, bit for bit
    rs, osum = _rollout("insertion", 2, 4, shape="all", chamfer=0.0)
    assert rs == INSERTION_R and osum == INSERTION_O
