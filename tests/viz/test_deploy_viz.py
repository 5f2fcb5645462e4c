"""``copskin deploy --viz``: the loop hands each tick to a DeployTap, the viewer shows it."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("viser")
pytest.importorskip("mujoco")
pytest.importorskip("onnxruntime")

POLICY = Path(__file__).resolve().parents[2] / "policies" / "balance" / "cop" / "policy.onnx"


class _Frame:
    """The parts of an XelaFrame the loop and the viewer read."""

    def __init__(self, forces, layout):
        self.forces, self.layout = forces, layout
        self.arrival, self.seq, self.time = time.monotonic(), 7, 1.7e9
        self.counts = np.full((len(forces), 3), 32768, np.uint16)
        self.temp = None

    def age(self, now=None):
        return 0.0

    def modules(self):
        return self.layout.split(self.forces)


class _Client:
    def __init__(self, frame):
        self.frame, self.layout = frame, frame.layout

    def latest(self):
        return self.frame


def test_tap_carries_each_tick_to_the_viewer():
    from copskin.hardware.deploy import DeployTap, Policy, load_sidecar, run_loop
    from copskin.hardware.hand import IdealHand, SafetyConfig, SafetyLayer
    from copskin.hardware.protocol import Layout
    from copskin.viz.server import Viewer
    from copskin.viz.sources import TapSource

    if not POLICY.is_file():
        pytest.skip(f"no shipped policy at {POLICY}")
    layout = Layout.allegro_right()
    forces = np.zeros((layout.num_taxels, 3))
    tip = layout.slice("index_tip")
    forces[tip.start + 12] = (0.0, 0.0, -0.4)  # a press on one taxel of the index tip
    side = load_sidecar(POLICY)
    hand = IdealHand()
    sent = []
    command = hand.command
    hand.command = lambda q: (sent.append(np.array(q, copy=True)), command(q))[-1]
    tap = DeployTap()
    stats = run_loop(Policy(str(POLICY)), side, _Client(_Frame(forces, layout)), hand,
                     SafetyLayer(SafetyConfig(max_age=10.0)), steps=4, tap=tap)
    assert stats.steps == 4 and tap.ticks == 4
    frame, q, q_target, obs, held, _ = tap.get()
    np.testing.assert_array_equal(q_target, sent[-1])  # the target the hand was sent last
    assert not held and obs.shape == (len(side["observation"]["layout"]),)

    viewer = Viewer(TapSource(tap), port=0, obs_names=side["observation"]["layout"],
                    trace_modules=tuple(side["observation"]["modules"]))
    try:
        assert viewer.update()
        snap = viewer.last_snapshot
        np.testing.assert_array_equal(snap.q_target, q_target)
        np.testing.assert_array_equal(snap.obs, obs)
        # the translucent hand is at the target, the solid one at q
        np.testing.assert_allclose(viewer._ghost._wxyz, viewer.kin.pose(q_target).local_wxyz)
        np.testing.assert_allclose(viewer._bodies._wxyz, viewer.kin.pose(q).local_wxyz)
        np.testing.assert_array_equal(viewer.last_view.cop.rows, [viewer.touch.modules.index("index_tip")])
        text = viewer._obs_text(obs)
        assert "index_tip" in text and "q/" not in text and "prev_action" not in text
    finally:
        viewer.stop()
