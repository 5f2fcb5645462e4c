"""``copskin emulate`` as a user runs it: a subprocess on a loopback port, read by the client."""

import os
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np

from copskin.cli import VERBS, build_parser
from copskin.hardware.calibration import XelaCalibration
from copskin.hardware.xela import XelaClient

ROOT = Path(__file__).resolve().parents[2]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_emulate_verb_registered_and_loopback_by_default():
    assert VERBS["emulate"][0] == "copskin.cli.emulate"
    args = build_parser("emulate").parse_args(["emulate", "--port", "5000"])
    assert args.host == "127.0.0.1" and args.format == "whole" and args.source == ["scripted"]


def test_emulate_subprocess_serves_the_client(tmp_path):
    port, cal = _free_port(), tmp_path / "skin.yaml"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen([sys.executable, "-m", "copskin.cli", "emulate", "--port", str(port), "--format",
                             "module", "--duration", "20", "--noise", "0", "--calibration-out", str(cal)],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        for line in proc.stdout:  # the calibration file is written before the server binds
            if "calibration" in line:
                break
        truth = XelaCalibration.load(cal)
        assert not truth.nominal
        with XelaClient(f"ws://127.0.0.1:{port}", calibration=truth, tare_on_connect=False,
                        backoff_initial=0.05, backoff_max=0.2) as cl:
            assert cl.wait_for(lambda s: s.accepted >= 150, 15.0)
            st = cl.stats()
            f = cl.latest()
        # 100 Hz scheduled; a starved subprocess streams slower (24.6 Hz measured at load ≈ 6), so
        # the bounds catch a stall or a runaway, not the exact rate
        assert st.total_rejected == 0 and 10 < st.rate_hz < 200
        # scripted presses on the four fingertips only, up to 1.5 N of normal load
        total = np.abs(f.forces).sum(-1)
        tips = np.zeros(368, bool)
        for n in ("index_tip", "middle_tip", "ring_tip", "thumb_tip"):
            tips[cl.layout.slice(n)] = True
        assert total[~tips].max() < 0.01 and total[tips].max() > 0.01
    finally:
        proc.terminate()
        proc.wait(10)


def test_emulate_sim_source_presses_the_chosen_pad():
    pytest = __import__("pytest")
    pytest.importorskip("mujoco")
    import time

    from copskin.cli.emulate import _source_from_args

    args = build_parser("emulate").parse_args(["emulate", "--source", "sim", "--press-module", "middle_tip",
                                               "--noise", "0"])
    source, truth = _source_from_args(args)
    time.sleep(0.5)  # the simulation follows the wall clock: let the probe reach the pad
    counts, _ = source.frame(0, 0.0)
    forces = truth.taxel_to_sensor(truth.counts_to_taxel_forces(counts))
    per = np.abs(forces).sum(-1)
    lay = source.layout
    assert per[lay.slice("middle_tip")].max() > 0.05
    assert np.delete(per, np.r_[lay.slice("middle_tip")]).max() < 0.01
