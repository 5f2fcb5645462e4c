"""Sysid that knows when it is wrong (issue 16, item 4, first part): the residual is reported
against the recording's measurement noise, and a fit that does not reach it warns."""

import numpy as np
import pytest

from copskin.sysid.identify import fit, noise_floor


def test_noise_floor_of_white_noise_on_motion():
    rng = np.random.default_rng(0)
    t = np.arange(4000) / 200.0
    motion = np.stack([0.2 * np.sin(2 * np.pi * 3 * t * t / 20), np.where(t > 7, 0.3, 0.0)], 1)  # chirp, step
    assert noise_floor(motion) < 5e-5
    est = noise_floor(motion + 1e-3 * rng.standard_normal(motion.shape))
    assert abs(est - 1e-3) < 0.05e-3, est
    with pytest.raises(ValueError, match="4 finite samples"):
        noise_floor(np.zeros((3, 2)))


def test_unmodelled_command_delay_warns(tiny_recording, hidden):
    """The recording's hand acts 10 ms after each target; the model assumes none."""
    from copskin.sysid.probes import make_plan
    from copskin.sysid.simulate import simulate_recording

    from .conftest import SHORT

    assert abs(noise_floor(tiny_recording.q) - 1e-3) < 0.1e-3
    ok = fit(tiny_recording, method="lsq", budget=40, threads=2)
    assert ok.rms_after_mrad < 1.2 * ok.noise_mrad and not ok.warnings()
    plan = make_plan(joints="index_1", kinds=("step", "ramp"), kp=3.0, kv=0.1, **SHORT)
    late = simulate_recording(plan, hidden, noise=1e-3, seed=3, command_delay=0.010)
    bad = fit(late, method="lsq", budget=40, threads=2)
    assert bad.rms_after_mrad > 1.5 * bad.noise_mrad
    assert any("measurement noise" in w and "command delay" in w for w in bad.warnings())
    # told the delay, the same fit explains the motion again
    told = fit(late, method="lsq", budget=40, threads=2, command_delay=0.010)
    assert not told.warnings()


def test_command_delay_identified_by_scan(tiny_recording, hidden):
    from copskin.sysid.identify import fit_with_delay
    from copskin.sysid.probes import make_plan
    from copskin.sysid.simulate import simulate_recording

    from .conftest import SHORT

    plan = make_plan(joints="index_1", kinds=("step", "ramp"), kp=3.0, kv=0.1, **SHORT)
    late = simulate_recording(plan, hidden, noise=1e-3, seed=3, command_delay=0.010)
    res = fit_with_delay(late, method="lsq", budget=30, threads=2, delays=[0.0, 0.005, 0.010, 0.015])
    assert res.config.command_delay == pytest.approx(0.010)
    assert [d for d, _ in res.delay_scan] == [0.0, 0.005, 0.010, 0.015]
    assert not res.warnings()
    with pytest.raises(ValueError, match="delays"):
        fit_with_delay(late, method="lsq", budget=5, delays=[-0.01])


def test_rejections_follow_the_residual_not_the_revert():
    """A fit is rejected when its residual is above the accepted multiple of the noise; a fit
    that could not improve on the nominal model is rejected only if the nominal fails too."""
    from copskin.robot.dynamics import HandDynamics
    from copskin.sysid.identify import FitResult
    from copskin.sysid.space import ParameterSpace, default_bounds

    nom = HandDynamics(kp=3.0, kv=0.1)
    space = ParameterSpace(("index_1",), ("kp",), default_bounds(3.0, 0.1), nom)

    def res(rms_mrad, reverted):
        return FitResult(nom, nom, space, 9e-6, (1e-3 * rms_mrad) ** 2, 10, 1.0, noise=1e-3, reverted=reverted)

    assert res(1.2, False).rejections() == [] and res(1.2, True).rejections() == []
    assert "did not improve" in res(1.2, True).warnings()[0]
    bad = res(3.0, True).rejections()
    assert len(bad) == 2 and "3.0x" in bad[0] and "nominal" in bad[1]
    assert res(3.0, False).rejections(accept_ratio=4.0) == []
