"""The stored insertion grasps: held by contact and friction only, at the randomization's worst case."""

import math

import numpy as np
import pytest

pytest.importorskip("mujoco")

from copskin.tasks import shapes as S  # noqa: E402
from copskin.tasks.grasp import WorstCase, load_grasps, verify_grasp  # noqa: E402
from copskin.tasks.insertion_scene import compile_scene  # noqa: E402


def test_stored_grasps_cover_every_shape():
    grasps, cfg = load_grasps()
    assert set(grasps) == set(S.SHAPES)
    model, _ = compile_scene(cfg)
    assert model.neq == 0  # nothing but contacts can hold the peg
    for s, g in grasps.items():
        assert len(g.contacts) >= 3 and "thumb_tip" in g.contacts
        assert g.drift < 3e-3
        assert len(g.targets) == len(g.qpos) == 16


def _check(shape):
    grasps, cfg = load_grasps()
    drift = verify_grasp(grasps[shape], cfg, WorstCase(), duration=2.0,
                         yaws=np.linspace(0, 2 * math.pi, 3, endpoint=False))
    assert np.all(drift < 3e-3), drift
    return drift


def test_grasp_holds_two_seconds_hexagon():
    _check("hexagon")


def test_opened_thumb_drops_the_peg():
    """The same replay with the thumb's targets opened drops the peg: the pads hold it."""
    import dataclasses

    grasps, cfg = load_grasps()
    g = grasps["square"]
    t = list(g.targets)
    t[13] -= 0.6  # thumb_1 opens
    t[14] -= 0.6
    opened = dataclasses.replace(g, targets=t)
    drift = verify_grasp(opened, cfg, WorstCase(), duration=1.0)
    assert drift[0] > 0.02


@pytest.mark.slow
@pytest.mark.parametrize("shape", S.SHAPES)
def test_grasp_holds_two_seconds(shape):
    _check(shape)
