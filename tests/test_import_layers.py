"""The layers of DESIGN.md as an import-linter contract (pyproject.toml ``[tool.importlinter]``):
imports go downward only, every import counted (those inside functions too), the known upward
ones listed with their reason; and a second contract: the library packages import neither
``copskin.cli`` nor rich nor argparse (the command layer talks to the person). ``make test``
runs them here."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import copskin

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "pyproject.toml"


def _lint(pythonpath: Path) -> subprocess.CompletedProcess:
    code = ("import sys; from importlinter.cli import lint_imports; "
            f"sys.exit(lint_imports(config_filename={str(CONFIG)!r}, no_cache=True, no_logo=True))")
    return subprocess.run([sys.executable, "-c", code], cwd=pythonpath,
                          env=dict(os.environ, PYTHONPATH=str(pythonpath)), capture_output=True, text=True, timeout=120)


def test_the_package_keeps_its_layers():
    assert Path(copskin.__file__).resolve().parent == ROOT / "copskin"  # the tree under test is this one
    proc = _lint(ROOT)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "2 kept, 0 broken" in proc.stdout, proc.stdout


def test_an_upward_import_breaks_the_contract(tmp_path):
    """The contracts can fail: the same tree with tactile importing rl, and sim importing rich
    and argparse, inside functions."""
    shutil.copytree(ROOT / "copskin", tmp_path / "copskin", ignore=shutil.ignore_patterns("__pycache__"))
    with open(tmp_path / "copskin" / "tactile" / "cop.py", "a") as fh:
        fh.write("\n\ndef _upward():\n    from copskin.rl import runner  # noqa: F401\n")
    with open(tmp_path / "copskin" / "sim" / "probe.py", "a") as fh:
        fh.write("\n\ndef _talks():\n    import argparse  # noqa: F401\n    from rich.table import Table  # noqa: F401\n")
    proc = _lint(tmp_path)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "copskin.tactile is not allowed to import copskin.rl" in proc.stdout, proc.stdout
    assert "0 kept, 2 broken" in proc.stdout, proc.stdout
    for lib in ("rich", "argparse"):
        assert f"copskin.sim.probe -> {lib}" in proc.stdout, proc.stdout
