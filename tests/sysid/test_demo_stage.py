import pytest
from rich.console import Console

from copskin.sysid.demo_stage import demo_stage

from .conftest import SHORT


def test_demo_stage_short(tmp_path):
    console = Console(record=True, width=160)
    s = demo_stage(tmp_path, console, budget=120, probe_overrides=SHORT)
    assert s["rms_after_mrad"] < 1.05 < 3 < s["rms_before_mrad"]
    assert s["max_err_pct"]["kp"] < 2 and s["max_err_pct"]["kv"] < 2 and s["max_err_pct"]["frictionloss"] < 10
    assert (tmp_path / "sysid_fit.png").stat().st_size > 20_000
    assert "index_3" in console.export_text()


@pytest.mark.slow
def test_demo_stage_full(tmp_path):
    s = demo_stage(tmp_path, Console(width=160))
    assert s["max_err_pct"]["kp"] < 2 and s["max_err_pct"]["kv"] < 2 and s["max_err_pct"]["frictionloss"] < 10
