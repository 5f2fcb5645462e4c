"""The hand's stage of `copskin demo`: one press per module, CoP against the applied force."""

import io

import pytest

pytest.importorskip("mujoco")


def test_demo_stage_rows_and_figure(tmp_path, monkeypatch):
    from rich.console import Console

    from copskin.cli.demo import hand_presses as ds

    monkeypatch.setattr("copskin.sim.render.gl_backend_error", lambda: "disabled in this test")
    buf = io.StringIO()
    rows = ds.demo_stage(tmp_path, Console(file=buf, width=140))
    assert [r["module"] for r in rows] == [t[0] for t in ds.demo_targets()]
    assert len(rows) == 18
    for r in rows:
        assert r["force_err_pct"] < 2.0, r
        assert r["point_err_mm"] < 1.0, r
        assert abs(r["sim_normal_N"] - r["applied_N"]) < 0.02 * r["applied_N"], r
        assert r["other_active"] == 0
    assert (tmp_path / "hand_presses.png").stat().st_size > 10_000
    text = buf.getvalue()
    assert "palm_3" in text and "worst force error" in text and "render skipped" in text
