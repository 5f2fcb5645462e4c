"""The viser page: its state after updates, the ``copskin viz`` command, and a real browser
(headless Chromium) drawing the taxel markers of a replayed recording."""

from __future__ import annotations

import importlib.util
import time

import numpy as np
import pytest

from copskin.cli import main

pytest.importorskip("viser")
pytest.importorskip("h5py")
pytest.importorskip("mujoco")

_spec = importlib.util.spec_from_file_location("viz_timeline_tests", __file__.replace("test_viewer", "test_timeline"))
_tl = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_tl)
make_press_recording = _tl.make_press_recording


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    path = tmp_path_factory.mktemp("viz") / "press.h5"
    make_press_recording(path, rows=100)
    return path


def test_viewer_sends_the_markers_of_the_row_shown(recording):
    from copskin.viz.server import Viewer
    from copskin.viz.sources import ReplaySource, load_replay

    clock = {"t": 0.0}
    src = ReplaySource(load_replay(recording), clock=lambda: clock["t"])
    viewer = Viewer(src, port=0)
    try:
        assert viewer.update() and viewer.last_snapshot.seq == 0
        assert len(viewer.last_view.cop.rows) == 0  # row 0: at rest
        clock["t"] = 1.0  # one second of playback at 1x: row 50, the full press
        viewer.update()
        snap, view = viewer.last_snapshot, viewer.last_view
        assert snap.seq == 50
        row = viewer.touch.modules.index("index_tip")
        np.testing.assert_array_equal(view.cop.rows, [row])
        # what the page holds is what the markers say
        np.testing.assert_allclose(viewer._dots.batched_positions, view.taxels.positions, atol=1e-6)
        np.testing.assert_array_equal(viewer._dots.batched_colors, view.taxels.colors)
        np.testing.assert_allclose(viewer._cop.points, view.cop.arrows, atol=1e-6)
        assert viewer._cop.visible
        viewer._last_slow = 0.0
        viewer._slow_update(view)
        assert viewer._slider.value == 50 and "50.0 Hz" in viewer._status.content
        assert "index_tip" in viewer._contacts.content
    finally:
        viewer.stop()


def test_cli_replay_runs_for_seconds_and_exits(recording, capsys):
    assert main(["viz", "--replay", str(recording), "--port", "0", "--seconds", "1", "--speed", "2"]) == 0
    out = capsys.readouterr().out
    assert "open http://127.0.0.1:" in out and "0 errors" in out


def _red(img: np.ndarray) -> int:
    """Pixels of the ramp's hot end (red, orange-red), not the orange tip pad (G/R ≈ 0.63)."""
    r, g, b = (img[..., k].astype(int) for k in range(3))
    return int(((r > 150) & (g < 0.45 * r) & (b < 0.45 * r)).sum())


@pytest.mark.slow
def test_browser_draws_taxel_markers_that_change_with_the_replay(recording):
    """Headless Chromium opens the page of a paused replay at row 0 (at rest), then the viewer
    seeks to row 50 (the full press on index_tip): the screenshots show the hand, no hot taxels
    at rest, hot taxels under the press, and differ where the markers are. Slow (issue 20): the
    first frame of WebGL on SwiftShader alone took 18 s of a loaded two-core machine; the fast
    suite keeps the same viewer and markers without the browser
    (``test_viewer_sends_the_markers_of_the_row_shown``)."""
    from copskin.viz.browser import BrowserError, HeadlessChromium, find_chromium, png_to_array
    from copskin.viz.markers import MarkerStyle
    from copskin.viz.server import Viewer
    from copskin.viz.sources import ReplaySource, load_replay

    if find_chromium() is None:
        pytest.skip("no Chromium on this machine: install Debian's 'chromium' (.ci/run does) or set COPSKIN_CHROMIUM")
    src = ReplaySource(load_replay(recording))
    src.timeline.pause(src.clock())
    from copskin.viz.kinematics import HandKinematics, camera_facing

    kin = HandKinematics()
    camera = camera_facing(kin.pose(src.data.q[0]), kin.modules, "index_tip", distance=0.07)
    viewer = Viewer(src, port=0, camera=camera, style=MarkerStyle(force_max=0.25)).start()
    try:
        try:
            browser = HeadlessChromium(size=(1000, 700))
        except BrowserError as e:
            pytest.skip(f"Chromium did not start: {e}")
        with browser:
            browser.open(viewer.url)

            def shot():
                img = png_to_array(browser.screenshot())
                h, w = img.shape[:2]
                return img[int(0.3 * h):, int(0.32 * w):int(0.65 * w)]  # the 3D view, clear of panels

            deadline, drawn = time.monotonic() + 120, None
            while time.monotonic() < deadline:  # the scene: the hand fills part of the view
                img = shot()
                if (img.min(-1) < 200).mean() > 0.05:
                    drawn = img
                    break
                time.sleep(0.25)
            assert drawn is not None, "the page never drew the hand"
            time.sleep(2.0)
            rest = shot()
            src.timeline.seek_index(50, src.clock())
            deadline, pressed = time.monotonic() + 60, None
            while time.monotonic() < deadline:
                img = shot()
                if _red(img) > 30:
                    pressed = img
                    break
                time.sleep(0.25)
    finally:
        viewer.stop()
    assert viewer.last_snapshot.seq == 50
    assert _red(rest) <= 3, f"hot taxels drawn at rest: {_red(rest)} px"
    assert pressed is not None, f"no hot taxel markers after the seek (last frame {_red(img)} px)"
    diff = np.abs(pressed.astype(int) - rest.astype(int)).max(-1)
    assert (diff > 40).sum() > 30


def test_client_source_reads_the_emulated_skin_through_the_protocol():
    """--xela / --source emulator: frames of an emulated skin (a static press, nominal skin, no
    noise) reach the snapshot as the forces that made them, with the client's counters."""
    pytest.importorskip("websockets")
    from copskin.hardware.calibration import XelaCalibration
    from copskin.hardware.emulator import XelaEmulator
    from copskin.hardware.protocol import Layout
    from copskin.hardware.sources import ResponseSource, StaticForces, TaxelResponse
    from copskin.hardware.xela import XelaClient
    from copskin.viz.sources import ClientSource

    layout = Layout.allegro_right()
    forces = np.zeros((layout.num_taxels, 3))
    forces[layout.slice("thumb_tip").start + 20] = (0.05, 0.0, -0.6)
    truth = XelaCalibration.nominal_for()
    with XelaEmulator(ResponseSource(StaticForces(forces), TaxelResponse(truth)), port=0, rate=50.0) as emu:
        with XelaClient(emu.url, calibration=truth, tare_on_connect=False) as client:
            assert client.wait_for(lambda s: s.accepted >= 5, 10.0), client.explain()
            src = ClientSource(client)
            snap = src.latest()
            np.testing.assert_allclose(snap.forces, forces, atol=0.5 / 700 * 1.8)
            assert snap.q is None and snap.seq >= 4
            st = src.status()
            assert st["rejected"] == 0 and not st["stale"] and st["age_s"] < 1.0 and st["accepted"] >= 5


@pytest.mark.parametrize("kw, name", [(dict(fps=0.0), "fps"), (dict(camera=(1, 2, 3)), "camera"),
                                      (dict(camera="front"), "camera"),
                                      (dict(trace_modules=("pinky_tip",)), "trace_modules")])
def test_bad_viewer_arguments_name_themselves(recording, kw, name):
    from copskin.viz.server import Viewer
    from copskin.viz.sources import ReplaySource, load_replay

    with pytest.raises(ValueError, match=name):
        Viewer(ReplaySource(load_replay(recording)), port=0, **kw)
