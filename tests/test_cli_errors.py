"""Every verb answers bad input with one readable line: ``copskin VERB: error: ...`` naming the
argument, exit code 2, and nothing written (issue 21). A real bug keeps its traceback."""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

import pytest

from copskin.cli import VERBS, main
from copskin.errors import (UsageError, output_dir, output_file, positive_float, positive_int, run_dir,
                            user_input)

# (argv, the argument the message must name). Paths are relative to a scratch directory that
# holds: afile (a plain file, not HDF5 or YAML), empty/ (a directory that is no run), run/ (a
# run directory: run.yaml, model_0.pt, metrics.jsonl) and exp/policy.onnx (an export without
# its policy.yaml). Every case must fail before any work starts.
CASES = [
    (["demo", "--contacts", "0"], "--contacts"),
    (["demo", "--noise", "-1"], "--noise"),
    (["demo", "--out", "afile"], "--out afile"),
    (["sensors", "--plot", "afile"], "--plot afile"),
    (["sensors", "--plot", "afile/figs"], "--plot afile/figs"),
    (["sensors", "--plots", "x"], "--plots"),  # unknown argument, reported by the verb
    (["hand", "--size", "0", "480"], "--size"),
    (["hand", "--render", "afile/hand.png"], "--render afile/hand.png"),
    (["hand", "--render", "empty"], "--render empty"),
    (["train", "--task", "foo"], "--task"),
    (["train", "--num-envs", "0"], "--num-envs"),
    (["train", "--iterations", "-3"], "--iterations"),
    (["train", "--out", "afile"], "--out afile"),
    (["train", "--resume", "empty"], "--resume empty"),
    (["train", "--set", "ball"], "--set"),
    (["train", "--set", "bogus=1"], "--set"),
    (["train", "--arch", "gru", "--history", "5"], "--history"),
    (["eval", "missing"], "RUN missing"),
    (["eval", "empty"], "RUN empty"),
    (["eval", "run", "--trials", "0"], "--trials"),
    (["eval", "run", "--checkpoint", "nope.pt"], "--checkpoint nope.pt"),
    (["eval", "run", "--out", "afile"], "--out afile"),
    (["export", "empty"], "RUN empty"),
    (["export", "run", "--steps", "0"], "--steps"),
    (["export", "run", "--out", "afile/exp"], "--out afile/exp"),
    (["sweep", "--iterations", "0"], "--iterations"),
    (["sweep", "--iterations", "2", "--task", "foo", "--print"], "--task"),
    (["sweep", "--iterations", "2", "--obs", "cop", "foo"], "--obs"),
    (["sweep", "--iterations", "2", "--print", "--", "--num-envs", "0"], "--num-envs"),
    (["sweep", "--iterations", "2", "--out", "afile"], "--out afile"),
    (["plot", "empty"], "RUN empty"),
    (["plot", "run", "--out", "afile/c.png"], "--out afile/c.png"),
    (["plot", "run", "--out", "curves.txt"], "--out curves.txt"),
    (["plot", "run", "--key", "no_such_metric"], "--key"),
    (["env", "balance", "--seconds", "-1"], "--seconds"),
    (["env", "foo"], "TASK"),
    (["env", "balance", "--num-envs", "0"], "--num-envs"),
    (["env", "balance", "--video", "afile/v.mp4"], "--video afile/v.mp4"),
    (["env", "balance", "--ball", "nope"], "--ball"),
    (["env", "balance", "--shape", "hexagon"], "--shape"),
    (["sysid", "probe", "--out", "p.h5", "--kinds", "foo"], "--kinds"),
    (["sysid", "probe", "--out", "p.h5", "--joints", "pinky"], "--joints"),
    (["sysid", "probe", "--out", "afile/p.h5"], "--out afile/p.h5"),
    (["sysid", "probe", "--out", "p.h5", "--rate", "0"], "--rate"),
    (["sysid", "probe", "--out", "p.h5", "--config", "nope.yaml"], "--config nope.yaml"),
    (["sysid", "simulate", "nope.h5", "--out", "r.h5"], "PLAN nope.h5"),
    (["sysid", "simulate", "afile", "--out", "r.h5"], "PLAN"),
    (["sysid", "simulate", "afile", "--out", "r.h5", "--noise", "-1"], "--noise"),
    (["sysid", "fit", "nope.h5", "--out", "a.yaml"], "RECORDING nope.h5"),
    (["sysid", "fit", "afile", "--out", "a.yaml", "--budget", "0"], "--budget"),
    (["sysid", "fit", "afile", "--out", "a.yaml", "--parameters", "kp,foo"], "--parameters"),
    (["sysid", "fit", "afile", "--out", "afile/a.yaml"], "--out afile/a.yaml"),
    (["emulate", "--port", "70000"], "--port"),
    (["emulate", "--duration", "-1"], "--duration"),
    (["emulate", "--source", "replay", "nope.h5"], "--source replay nope.h5"),
    (["emulate", "--source", "foo"], "--source"),
    (["emulate", "--calibration-out", "afile/c.yaml"], "--calibration-out afile/c.yaml"),
    (["emulate", "--source", "sim", "--press-module", "index_toe"], "--press-module"),
    (["deploy", "--policy", "missing.onnx"], "--policy missing.onnx"),
    (["deploy", "--policy", "exp/policy.onnx"], "--policy exp/policy.onnx"),  # no sidecar next to it
    (["deploy", "--policy", "exp/policy.onnx", "--steps", "0"], "--steps"),
    (["deploy", "--policy", "exp/policy.onnx", "--sidecar", "afile"], "--sidecar afile"),
    (["deploy", "--policy", "exp/policy.onnx", "--sidecar", "afile", "--record", "afile/r.h5"], "--record"),
    (["deploy", "--policy", "exp/policy.onnx", "--sidecar", "afile", "--hand", "ideal"], "--xela"),
    (["deploy", "--policy", "exp/policy.onnx", "--max-hold", "-1"], "--max-hold"),
    (["hw", "check", "--xela", "http://robot:5000"], "--xela"),
    (["hw", "check", "--xela", "ws://127.0.0.1:9", "--seconds", "0"], "--seconds"),
    (["hw", "check", "--xela", "ws://127.0.0.1:9", "--out", "afile/skin.yaml"], "--out afile/skin.yaml"),
    (["hw", "check", "--xela", "ws://127.0.0.1:9", "--calibration", "nope.yaml"], "--calibration nope.yaml"),
    (["hw", "check", "--xela", "ws://127.0.0.1:9", "--calibration", "afile"], "--calibration afile"),
    (["hw", "check", "--xela", "ws://127.0.0.1:9", "--press-module", "pinky_tip"], "--press-module"),
    (["hw", "check", "--xela", "ws://127.0.0.1:9", "--record", "afile"], "--record afile"),
    (["analyze", "probe", "empty"], "RUN empty"),
    (["analyze", "probe", "run", "--train", "0"], "--train"),
    (["analyze", "probe", "run", "--test", "4", "--rollout", "4"], "--rollout"),
    (["analyze", "mass", "missing"], "RUN missing"),
    (["analyze", "mass", "run", "--masses", "0.1"], "--masses"),
    (["analyze", "mass", "run", "run", "--checkpoint", "run/model_0.pt"], "--checkpoint"),
    (["analyze", "collect", "run", "--trajectories", "0"], "--trajectories"),
    (["analyze", "collect", "run", "--out", "empty"], "--out empty"),
    (["viz", "--replay", "nope.h5"], "--replay nope.h5"),
    (["viz", "--replay", "afile"], "--replay afile"),
    (["viz", "--xela", "http://robot:5000"], "--xela"),
    (["viz", "--source", "sim", "--press-module", "palm_9"], "--press-module"),
    (["viz", "--replay", "afile", "--screenshot", "shot.png"], "--screenshot"),
    (["viz", "--source", "lab"], "--source"),
    (["calibrate", "collect", "--samples", "0"], "--samples"),
    (["calibrate", "collect", "--module", "palm_1"], "--module"),
    (["calibrate", "collect", "--pose", "1,2"], "--pose"),
    (["calibrate", "collect", "--out", "afile/d.h5"], "--out afile/d.h5"),
    (["calibrate", "fit", "nope.h5"], "DATA nope.h5"),
    (["calibrate", "fit", "afile"], "DATA"),
    (["calibrate", "fit", "afile", "--steps", "-1"], "--steps"),
    (["calibrate", "export", "nope.h5", "--finger", "index", "--module", "index_tip"], "RECORDING nope.h5"),
    (["calibrate", "export", "afile", "--finger", "thumb", "--module", "index_tip"], "--finger"),
    (["calibrate", "align", "nope.h5"], "PAIRED nope.h5"),
    (["calibrate", "align", "afile", "--modules", "palm_9"], "--modules"),
    (["calibrate", "align", "afile", "--steps", "0"], "--steps"),
    (["calibrate", "delay", "nope.h5"], "DATA nope.h5"),
    (["calibrate", "delay", "afile", "--max-lag", "0"], "--max-lag"),
]

#: verbs with actions: the prog of their messages is "copskin VERB ACTION"
ACTIONS = {"sysid": ("probe", "simulate", "fit"), "analyze": ("probe", "mass", "collect"),
           "calibrate": ("collect", "fit", "export", "align", "delay"), "hw": ("check",)}


def _prog(argv) -> str:
    verb = argv[0]
    return f"copskin {verb} {argv[1]}" if verb in ACTIONS else f"copskin {verb}"


@pytest.fixture
def scratch(tmp_path, monkeypatch):
    """A working directory holding the inputs of :data:`CASES` (defaults like ``--out runs``
    land here too, so the snapshot sees anything a verb writes)."""
    from copskin.rl.config import RunConfig

    (tmp_path / "afile").write_text("not a recording\n")
    (tmp_path / "empty").mkdir()
    run = tmp_path / "run"
    run.mkdir()
    RunConfig(task="balance").save(run / "run.yaml")
    (run / "model_0.pt").write_bytes(b"")
    (run / "metrics.jsonl").write_text('{"iteration": 0, "env_steps": 10, "mean_reward": 1.0}\n'
                                       '{"iteration": 1, "env_steps": 20, "mean_reward": 2.0}\n')
    (tmp_path / "exp").mkdir()
    (tmp_path / "exp" / "policy.onnx").write_bytes(b"")
    monkeypatch.chdir(tmp_path)
    return tmp_path


def _snapshot(root: Path) -> dict:
    return {str(p.relative_to(root)): (p.is_dir(), p.stat().st_size, p.stat().st_mtime_ns)
            for p in sorted(root.rglob("*"))}


def _main(argv) -> int:
    try:
        return main(argv)
    except SystemExit as exc:  # argparse's own errors exit
        return exc.code


def test_every_verb_and_action_has_two_bad_inputs():
    seen: dict[str, int] = {}
    for argv, _ in CASES:
        key = _prog(argv)
        seen[key] = seen.get(key, 0) + 1
    want = {f"copskin {v} {a}" for v, acts in ACTIONS.items() for a in acts} | \
           {f"copskin {v}" for v in VERBS if v not in ACTIONS}
    assert set(seen) == want
    assert {k: n for k, n in seen.items() if n < 2} == {}


@pytest.mark.parametrize("argv,arg", CASES, ids=[" ".join(a) for a, _ in CASES])
def test_bad_input_is_one_line_exit_2_nothing_written(argv, arg, scratch, capsys):
    before = _snapshot(scratch)
    rc = _main(argv)
    out, err = capsys.readouterr()
    assert rc == 2, (out, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"{_prog(argv)}: error: "), lines[0]
    assert arg in lines[0], lines[0]
    assert "Traceback" not in err and out == ""
    assert _snapshot(scratch) == before


def test_debug_shows_the_traceback_of_a_user_error(scratch):
    with pytest.raises(UsageError, match="RUN missing: no such directory"):
        main(["--debug", "eval", "missing"])
    with pytest.raises(UsageError, match="RUN missing"):  # after the verb too
        main(["eval", "missing", "--debug"])


def test_a_bug_keeps_its_traceback(scratch, monkeypatch):
    import copskin.cli.demo

    def broken(args):
        raise ValueError("a bug, not the user's input")

    monkeypatch.setattr(copskin.cli.demo, "run", broken)
    with pytest.raises(ValueError, match="a bug"):
        main(["demo"])


def test_command_line_exit_code_and_message(tmp_path):
    """As a user runs it: the process exits 2 with one line and no traceback, and makes no run directory."""
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    proc = subprocess.run([sys.executable, "-m", "copskin", "train", "--task", "foo"], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        "copskin train: error: --task 'foo': expected one of ['balance', 'insertion'] or package.module:Class "
        "(a Task subclass)"]
    assert list(tmp_path.iterdir()) == []


# --- the checks themselves --------------------------------------------------------------------
def test_argument_types():
    assert positive_int("3") == 3 and positive_float("0.5") == 0.5
    for f, text in ((positive_int, "0"), (positive_int, "1.5"), (positive_float, "-1"), (positive_float, "nan"),
                    (positive_float, "inf")):
        with pytest.raises(argparse.ArgumentTypeError, match=f"got '{text}'"):
            f(text)


def test_path_checks(tmp_path):
    f = tmp_path / "f"
    f.write_text("x")
    assert output_file(tmp_path / "new" / "deeper" / "a.h5", "--out") == tmp_path / "new" / "deeper" / "a.h5"
    assert not (tmp_path / "new").exists()  # checks create nothing
    with pytest.raises(UsageError, match=f"--out {tmp_path}: is a directory"):
        output_file(tmp_path, "--out")
    with pytest.raises(UsageError, match="is not a directory"):
        output_file(f / "a.h5", "--out")
    with pytest.raises(UsageError, match="--plot .*: not a directory"):
        output_dir(f, "--plot")
    with pytest.raises(UsageError, match="not a run directory \\(no run.yaml\\)"):
        run_dir(tmp_path, "RUN")
    (tmp_path / "run.yaml").write_text("{}")
    with pytest.raises(UsageError, match="no model_\\*.pt"):
        run_dir(tmp_path, "RUN", need=("run.yaml", "model_*.pt"))
    if os.geteuid() != 0:  # root may write anywhere
        ro = tmp_path / "ro"
        ro.mkdir(mode=0o500)
        with pytest.raises(UsageError, match="not writable"):
            output_file(ro / "a.h5", "--out")


def test_user_input_maps_only_the_named_errors():
    with pytest.raises(UsageError, match="^--rate: expected a positive number, got 0$"):
        with user_input("probe settings", fields={"rate": "--rate"}):
            raise ValueError("rate: expected a positive number, got 0")
    with pytest.raises(UsageError, match="^DATA x.h5: line one line two$"):  # one line
        with user_input("DATA x.h5"):
            raise ValueError("line one\nline two")
    with pytest.raises(TypeError):
        with user_input("DATA x.h5"):
            raise TypeError("a bug")
