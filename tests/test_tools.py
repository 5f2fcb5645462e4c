"""The maintainer commands of ``copskin/cli/tools/``: each parses its command line, and a bad
one exits 2 with argparse's message."""

import importlib

import pytest


@pytest.mark.parametrize("name", ["ship", "grasps", "balance_controller"])
def test_tool_help_and_bad_arguments(name, capsys):
    mod = importlib.import_module(f"copskin.cli.tools.{name}")
    with pytest.raises(SystemExit) as exc:
        mod.main(["--help"])
    assert exc.value.code == 0 and f"python -m copskin.cli.tools.{name}" in capsys.readouterr().out
    with pytest.raises(SystemExit) as exc:
        mod.main(["A", "B", "--no-such-flag"] if name == "ship" else ["--no-such-flag"])
    assert exc.value.code == 2 and "unrecognized arguments: --no-such-flag" in capsys.readouterr().err


def test_ship_tool_reports_a_missing_run(tmp_path, capsys):
    from copskin.cli.tools.ship import main

    with pytest.raises(SystemExit) as exc:
        main([str(tmp_path / "none"), str(tmp_path / "out")])
    assert exc.value.code == 2 and "error:" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()
