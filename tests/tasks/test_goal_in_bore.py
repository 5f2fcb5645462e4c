"""The in-bore goal test (``goal_in_bore``): with the hole's lead-in, the distance test alone
(peg origin within ``goal_eps`` = 3 mm of the hole floor) passes a head jammed in the funnel's
mouth; the in-bore test also asks for the head's full-width section below the funnel."""

import math

import pytest
import torch

pytest.importorskip("mujoco")

from copskin import tasks  # noqa: E402
from copskin.tasks import shapes as S  # noqa: E402
from copskin.tasks.insertion import InsertionConfig, bore_height_limit, goal_height_limit, goal_reached_at  # noqa: E402
from copskin.tasks.insertion_script import run_scripted  # noqa: E402

torch.set_num_threads(1)


def test_bore_height_limit_is_the_bore_top_less_the_chamfer():
    assert bore_height_limit(0.008, 0.008) == pytest.approx(0.015 - 0.006 - 0.008)   # 1 mm
    assert bore_height_limit(0.008, 0.0) == pytest.approx(0.015 - 0.008)             # plain hole: 7 mm
    assert bore_height_limit(0.0, 0.008) == pytest.approx(0.015 - 0.006)
    assert goal_height_limit(InsertionConfig()) == math.inf
    assert goal_height_limit(InsertionConfig(goal_in_bore=True)) == pytest.approx(0.001)


def test_goal_reached_at_with_a_height_limit():
    hole = torch.tensor([[0.1, 0.2, 0.05]] * 3, dtype=torch.float64)
    peg = hole + torch.tensor([[0.0, 0.0, 0.002], [0.002, 0.0, 0.0005], [0.0, 0.0, 0.004]], dtype=torch.float64)
    assert goal_reached_at(peg, hole, 0.003).tolist() == [True, True, False]
    assert goal_reached_at(peg, hole, 0.003, 0.001).tolist() == [False, True, False]


def test_goal_in_bore_must_be_a_bool():
    with pytest.raises(ValueError, match="goal_in_bore"):
        InsertionConfig(goal_in_bore="yes").validate()


def _descend(yaw, goal_in_bore):
    env = tasks.make("insertion", 1, "cop", 0, shape="hexagon", randomize=False, peg_yaw=(yaw, yaw), hand_lift=True,
                     goal_in_bore=goal_in_bore)
    assert env.cfg.lead_in > 0
    return run_scripted(env, seconds=4.0, speed=0.01)


def test_a_hexagon_turned_half_its_period_passes_the_distance_test_but_not_the_bore():
    """Turned 30°, the hexagon's corners (15 mm) stand 0.7 mm past the bore's inradius: it stops
    in the funnel with its bottom within 3 mm of the floor (measured: success under the distance
    test, with 27° of yaw left), which the in-bore test refuses; aligned, it passes both."""
    half = S.SYMMETRY["hexagon"] / 2
    jammed = _descend(half, False)
    assert bool(jammed["success"][0])
    assert not bool(_descend(half, True)["success"][0])
    assert bool(_descend(0.0, True)["success"][0])
