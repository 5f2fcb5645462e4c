"""The layers of DESIGN.md as an import-linter contract (pyproject.toml ``[tool.importlinter]``):
imports go downward only, every import counted (those inside functions too), the known upward
ones listed with their reason. ``make test`` runs it here."""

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
    assert "1 kept, 0 broken" in proc.stdout, proc.stdout


def test_an_upward_import_breaks_the_contract(tmp_path):
    """The contract can fail: the same tree with tactile importing rl inside a function."""
    shutil.copytree(ROOT / "copskin", tmp_path / "copskin", ignore=shutil.ignore_patterns("__pycache__"))
    with open(tmp_path / "copskin" / "tactile" / "cop.py", "a") as fh:
        fh.write("\n\ndef _upward():\n    from copskin.rl import runner  # noqa: F401\n")
    proc = _lint(tmp_path)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "copskin.tactile is not allowed to import copskin.rl" in proc.stdout, proc.stdout
