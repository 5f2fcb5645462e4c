import numpy as np
import pytest
from rich.console import Console

from copskin.cli.demo.actuator_fit import demo_stage

from .conftest import SHORT


def test_demo_stage_short(tmp_path, monkeypatch, noisy_recording, lsq_fit):
    """The stage on the short plan. It simulates the same recording as the ``noisy_recording``
    fixture (plan, hidden seed 1, noise seed 2) and fits it by least squares, which converges
    in fewer rollouts than either budget: the stage's fit call is checked to receive exactly that
    recording and an lsq budget that the shared fit stayed under, and gets the shared result."""
    import copskin.cli.demo.actuator_fit as stage

    calls = []

    def shared_fit(rec, method="lsq", budget=None, **kw):
        calls.append((method, budget, kw))
        for name in ("time", "q", "q_target"):
            np.testing.assert_array_equal(getattr(rec, name), getattr(noisy_recording, name))
        assert method == "lsq" and lsq_fit.rollouts < budget and not kw
        return lsq_fit

    monkeypatch.setattr(stage, "fit", shared_fit)
    console = Console(record=True, width=160)
    s = demo_stage(tmp_path, console, budget=120, probe_overrides={**SHORT, "kinds": ("step", "ramp", "chirp")})
    assert len(calls) == 1
    assert s["rms_after_mrad"] < 1.05 < 3 < s["rms_before_mrad"]
    assert s["max_err_pct"]["kp"] < 2 and s["max_err_pct"]["kv"] < 2 and s["max_err_pct"]["frictionloss"] < 10
    assert (tmp_path / "sysid_fit.png").stat().st_size > 20_000
    assert "index_3" in console.export_text()


@pytest.mark.slow
def test_demo_stage_full(tmp_path):
    s = demo_stage(tmp_path, Console(width=160))
    assert s["max_err_pct"]["kp"] < 2 and s["max_err_pct"]["kv"] < 2 and s["max_err_pct"]["frictionloss"] < 10
