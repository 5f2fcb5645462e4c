"""The insertion demo stage: aligned pegs go in, turned non-circular ones stay out."""

import pytest

pytest.importorskip("mujoco")

from copskin.cli.demo.insertion import demo_stage  # noqa: E402
from copskin.tasks import shapes as S  # noqa: E402


@pytest.mark.slow
def test_demo_stage(tmp_path):
    rows = demo_stage(tmp_path, render=False)
    assert len(rows) == 12
    for r in rows:
        expected = r["yaw_deg"] == 0 or r["shape"] == "circle"
        assert r["success"] == expected, r
