"""Shared pieces of the hardware tests: a randomized emulated skin and loopback servers.

All traffic stays on 127.0.0.1 with ephemeral ports; every server and client is stopped by
its fixture."""

import pytest

from copskin.hardware.emulator import XelaEmulator
from copskin.hardware.protocol import Layout
from copskin.hardware.sources import TaxelResponse
from copskin.hardware.xela import XelaClient


@pytest.fixture(scope="session")
def layout():
    return Layout.allegro_right()


@pytest.fixture
def skin():
    """A skin unlike nominal (offsets ±1500 counts, gains ±20 %, rotations turned 8°), no noise."""
    return TaxelResponse.randomized(seed=7, noise=0.0)


@pytest.fixture
def servers():
    """Factory of background emulators on loopback; all stopped at teardown."""
    made = []

    def make(source, **kw):
        kw.setdefault("port", 0)
        kw.setdefault("rate", 100.0)
        emu = XelaEmulator(source, host="127.0.0.1", **kw).start_background()
        made.append(emu)
        return emu

    yield make
    for e in made:
        e.stop_background()


@pytest.fixture
def clients():
    made = []

    def make(url, **kw):
        kw.setdefault("backoff_initial", 0.05)
        kw.setdefault("backoff_max", 0.4)
        c = XelaClient(url, **kw).start()
        made.append(c)
        return c

    yield make
    for c in made:
        c.stop()



@pytest.fixture
def real_servers():
    """Factory of :class:`realserver.RealShapeServer` (real-message shapes) on loopback."""
    import importlib.util
    from pathlib import Path

    spec = importlib.util.spec_from_file_location("hw_realserver", Path(__file__).with_name("realserver.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    RealShapeServer = mod.RealShapeServer
    made = []

    def make(**kw):
        s = RealShapeServer(**kw).start()
        made.append(s)
        return s

    yield make
    for s in made:
        s.stop()


@pytest.fixture(scope="session")
def exported(tmp_path_factory):
    """A briefly trained balance policy (cop, GRU), exported with its sidecar (once per session)."""
    pytest.importorskip("mujoco")
    pytest.importorskip("rsl_rl")
    pytest.importorskip("onnxruntime")
    from copskin.rl.config import preset
    from copskin.rl.export import export_run
    from copskin.rl.runner import train

    out = tmp_path_factory.mktemp("deploy")
    cfg = preset("cpu", task="balance", obs="cop", arch="gru", num_envs=4, iterations=1,
                 save_interval=1, num_steps_per_env=4)
    cfg.actor.rnn_hidden_dim = cfg.critic.rnn_hidden_dim = 16
    cfg.actor.hidden_dims = cfg.critic.hidden_dims = (16, 16)
    run_dir = train(cfg, out=out, console=False)["run_dir"]
    return export_run(run_dir, out=out / "export", steps=10)["dir"]


@pytest.fixture
def quick_rate(monkeypatch):
    """``copskin deploy`` measures the stream rate over 0.3 s instead of 1 s (on a 100 Hz stream:
    30 frames instead of 100, the derived watchdog age is the 0.1 s floor either way). Not for
    slow streams: :func:`~copskin.hardware.bringup.measure_rate` needs 3 frames in its window."""
    from copskin.cli import deploy
    from copskin.hardware.bringup import measure_rate

    monkeypatch.setattr(deploy, "measure_rate", lambda client, seconds=1.0: measure_rate(client, min(seconds, 0.3)))
