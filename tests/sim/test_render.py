"""`copskin hand --render`: an offscreen image of the hand with pads and CoP arrows."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("mujoco")

ROOT = Path(__file__).resolve().parents[2]


def test_hand_render_writes_an_image(tmp_path, gl_backend):
    backend = gl_backend
    if backend is None:
        pytest.skip("no offscreen GL backend (MUJOCO_GL=egl needs libegl1, osmesa needs libosmesa6): "
                    "rendering not tested here")
    out = tmp_path / "hand.png"
    env = dict(os.environ, MUJOCO_GL=backend, PYTHONPATH=str(ROOT))
    code = ("import argparse, sys; from copskin.cli import hand; p = argparse.ArgumentParser(); "
            "hand.add_arguments(p); sys.exit(hand.run(p.parse_args(sys.argv[1:])))")
    proc = subprocess.run([sys.executable, "-c", code, "--render", str(out), "--size", "320", "240"],
                          env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    import matplotlib.image

    img = matplotlib.image.imread(out)
    assert img.shape[:2] == (240, 320)
    rgb = img[..., :3]
    # the hand is drawn (not a blank frame), pads of every colour class and the CoP arrows show
    assert (rgb.max(axis=-1) > 0.2).mean() > 0.05
    red = (rgb[..., 0] > 0.6) & (rgb[..., 1] < 0.3) & (rgb[..., 2] < 0.3)  # pressed pads
    yellow = (rgb[..., 0] > 0.7) & (rgb[..., 1] > 0.7) & (rgb[..., 2] < 0.3)  # CoP arrows
    blue = (rgb[..., 2] > 0.5) & (rgb[..., 0] < 0.3)  # phalanx pads
    assert red.sum() > 50 and yellow.sum() > 20 and blue.sum() > 50
    assert "palm_1: applied 2.00 N" in proc.stdout.replace("\n", " ") or "palm_1" in proc.stdout
    assert np.isfinite(rgb).all()
