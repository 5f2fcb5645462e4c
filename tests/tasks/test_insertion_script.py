"""Physics check: a held peg carried straight down over an aligned hole reaches success; the
same motion with a straight head turned off its symmetry does not, and a chamfered head turned
30 % of its period off is turned into the hole by the rim."""

import math

import pytest
import torch

pytest.importorskip("mujoco")

from copskin import tasks  # noqa: E402
from copskin.tasks import shapes as S  # noqa: E402
from copskin.tasks.insertion_script import run_scripted  # noqa: E402

torch.set_num_threads(1)


def test_scripted_descent_inserts_every_aligned_shape():
    env = tasks.make("insertion", 6, "cop", 0, shape="all", randomize=False, peg_yaw=(0.0, 0.0), hand_lift=True)
    dz0 = -env.goal_vector()[:, 2].clone()  # head bottom above the floor at the start (m)
    res = run_scripted(env, seconds=6.0, speed=0.01)
    assert bool(res["success"].all()), res
    assert torch.all(res["yaw_error"] < math.radians(5)), res["yaw_error"]  # aligned, and stays so (measured <= 2.6 deg)
    # the peg follows the hand: success when the head is within eps of the floor, after
    # (dz0 - eps) / v seconds, give or take the servo lag and the grasp's give
    expected = (dz0 - env.cfg.goal_eps) / 0.01
    assert torch.all((res["time"] - expected).abs() < 0.5), (res["time"], expected)


def _descend(shape, yaw, chamfer):
    """The scripted descent into the plain hole (``lead_in=0``: these checks are the chamfer's;
    the lead-in's own is in test_shapes.py)."""
    env = tasks.make("insertion", 1, "cop", 0, shape=shape, randomize=False, peg_yaw=(yaw, yaw), hand_lift=True,
                     chamfer=chamfer, lead_in=0.0)
    return run_scripted(env, seconds=5.0, speed=0.01)


def _misaligned(shape):
    res = _descend(shape, S.SYMMETRY[shape] / 2, 0.0)  # the straight prism
    assert not bool(res["success"].any())
    assert float(res["d_min"][0]) > S.HOLE_DEPTH * 0.6  # it stays on the rim


def test_scripted_descent_misaligned_square_stays_out():
    _misaligned("square")


@pytest.mark.slow
@pytest.mark.parametrize("shape", [s for s in S.SHAPES if s not in ("circle", "square")])
def test_scripted_descent_misaligned_stays_out(shape):
    _misaligned(shape)


@pytest.mark.parametrize("shape", [s for s in S.SHAPES if s != "circle"])
def test_the_chamfer_turns_a_misaligned_head_into_its_hole(shape):
    """30 % of the symmetry period off (measured: every shape; straight heads go in only up to
    0.1–0.35 rad off): chamfered, the descent succeeds; straight, it stays on the rim."""
    yaw = 0.3 * S.SYMMETRY[shape]
    assert bool(_descend(shape, yaw, S.CHAMFER_HEIGHT)["success"][0]), shape
    if shape in ("square", "triangle"):
        res = _descend(shape, yaw, 0.0)
        assert not bool(res["success"][0]) and float(res["d_min"][0]) > S.HOLE_DEPTH * 0.6


def test_run_scripted_needs_the_lift():
    env = tasks.make("insertion", 1, "base", 0, shape="circle", randomize=False)
    with pytest.raises(ValueError, match="hand_lift"):
        run_scripted(env, seconds=0.1)
