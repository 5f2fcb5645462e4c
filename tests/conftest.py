"""Fixtures shared across the test packages."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def pytest_configure(config):
    """Under pytest-xdist (`make test`), each worker gets its share of the cores for torch's
    intra-op threads, so N workers do not run N × cores threads on N cores."""
    workers = os.environ.get("PYTEST_XDIST_WORKER_COUNT")
    if workers:
        import torch

        torch.set_num_threads(max(1, (os.cpu_count() or 1) // int(workers)))


@pytest.fixture(scope="session")
def gl_backend():
    """The first MUJOCO_GL backend that can make an offscreen context here, or None. Probed
    once per session, each in a subprocess (MuJoCo reads MUJOCO_GL once, at its first import)."""
    for backend in ("egl", "osmesa"):
        env = dict(os.environ, MUJOCO_GL=backend, PYTHONPATH=str(ROOT))
        code = "from copskin.sim.render import gl_backend_error as e; import sys; sys.exit(1 if e() else 0)"
        if subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, timeout=60).returncode == 0:
            return backend
    return None
