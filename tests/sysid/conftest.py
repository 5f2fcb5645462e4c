"""Short probe plans and simulated recordings shared by the sysid tests."""

import pytest
import torch

torch.set_num_threads(1)

#: a short plan: 0.3 s holds, 0.3 s step holds, 1 s ramps, 1.5 s chirps (index finger: ~13 s), with the
#: amplitudes of the plan before issue 16 (0.2 rad steps, 0.1 rad chirps; the tolerances below were set on them)
SHORT = dict(settle=0.3, step_hold=0.3, ramp_amplitude=0.2, ramp_rate=0.4, chirp_duration=1.5, chirp_f1=3.0,
             step_amplitude=0.2, chirp_amplitude=0.1)


@pytest.fixture(scope="session")
def short_plan():
    from copskin.sysid.probes import make_plan

    return make_plan(joints="index", kinds=("step", "ramp", "chirp"), kp=3.0, kv=0.1, **SHORT)


@pytest.fixture(scope="session")
def hidden():
    from copskin.sysid.simulate import hidden_dynamics

    return hidden_dynamics(3.0, 0.1, seed=1)


@pytest.fixture(scope="session")
def noisy_recording(short_plan, hidden):
    from copskin.sysid.simulate import simulate_recording

    return simulate_recording(short_plan, hidden, noise=1e-3, seed=2)


@pytest.fixture(scope="session")
def tiny_recording(hidden):
    """One joint (index_1), a step and a ramp: a 3-parameter problem for the method checks."""
    from copskin.sysid.probes import make_plan
    from copskin.sysid.simulate import simulate_recording

    plan = make_plan(joints="index_1", kinds=("step", "ramp"), kp=3.0, kv=0.1, **SHORT)
    return simulate_recording(plan, hidden, noise=1e-3, seed=3)


@pytest.fixture(scope="session")
def lsq_fit(noisy_recording):
    """Least squares on :func:`noisy_recording` (index finger, 12 parameters): 106 rollouts, under
    every budget that asks for it (the identify test's 200, the demo stage's 120)."""
    from copskin.sysid.identify import fit

    return fit(noisy_recording, method="lsq", budget=200, threads=2)
