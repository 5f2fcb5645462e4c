"""Fixtures shared across the test packages."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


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
