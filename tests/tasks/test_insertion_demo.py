"""The insertion demo stage (see its docstring): aligned pegs go in; turned by half their
symmetry period, the circle goes in, the hexagon meets the goal test without turning in (its
head overlaps the hole by only 0.7 mm at 30°, less than the lead-in's widening at the goal
height), the other four stop in the funnel or on the rim, still misaligned."""

import math

import pytest

pytest.importorskip("mujoco")

from copskin.cli.demo.insertion import demo_stage  # noqa: E402
from copskin.tasks import shapes as S  # noqa: E402

#: the straight hole admits a head up to this far off (hexagon 12.3°, the others ≤ 13.7°)
_STRAIGHT_FIT_DEG = 14.0


@pytest.mark.slow
def test_demo_stage(tmp_path):
    rows = demo_stage(tmp_path, render=False)
    assert len(rows) == 12
    for r in rows:
        turned = r["yaw_deg"] != 0
        expected = not turned or r["shape"] in ("circle", "hexagon")
        assert r["success"] == expected, r
        if not turned and S.SYMMETRY[r["shape"]]:
            assert r["yaw_end_deg"] < _STRAIGHT_FIT_DEG, r
        if turned and r["shape"] != "circle":
            assert math.isclose(r["yaw_deg"], math.degrees(S.SYMMETRY[r["shape"]]) / 2)
            # measured 27° (hexagon, at its success) and 29–89° (the others, at the end): none
            # turned in, the hexagon's success is the goal test's, not the chamfer's
            assert r["yaw_end_deg"] > 20.0, r
