"""`copskin demo` and the command line: the tour runs and its numbers say what the README says."""

import json

import pytest

from copskin.cli import VERBS, build_parser, main


def test_help_lists_every_verb(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    out = capsys.readouterr().out
    for verb in VERBS:
        assert verb in out


def test_demo_tactile_stages(tmp_path):
    assert main(["demo", "--out", str(tmp_path), "--contacts", "200", "--no-sim"]) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["sensors"] == {"modules": 18, "taxels": 368}
    rows = {(r["module"], r["method"]): r for r in summary["round_trips"]}
    for module in ("4x4 patch", "4x6 palm", "curved tip"):
        assert rows[module, "refined"]["point_mean_mm"] < 0.1
        assert rows[module, "paper"]["point_mean_mm"] > 5 * rows[module, "refined"]["point_mean_mm"]
    assert summary["whole_hand"]["active"] == ["index_tip", "thumb_tip", "palm_2"]
    for name in ("modules.png", "cop.png"):
        assert (tmp_path / name).stat().st_size > 20_000


@pytest.mark.slow
def test_full_demo(tmp_path):
    assert main(["demo", "--out", str(tmp_path), "--contacts", "100"]) == 0
    assert (tmp_path / "summary.json").exists()


def test_bad_demo_arguments(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:  # argparse: the value is checked by its type
        main(["demo", "--out", str(tmp_path / "d"), "--contacts", "0"])
    assert exc.value.code == 2 and "argument --contacts: expected an integer >= 1" in capsys.readouterr().err
    assert not (tmp_path / "d").exists()
    assert build_parser("demo").parse_args(["demo"]).out == "demo_out"
