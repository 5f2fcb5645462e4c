"""The web viewer: a viser server that draws the hand, its taxels and CoP from a
:class:`~.sources.ViewSource` (``viser``, the ``viz`` extra).

The page (open ``http://HOST:PORT`` in a browser):

* the hand in 3D — every drawn geom of the MuJoCo model (:mod:`.kinematics`) under one scene
  node per body, nested as the kinematic tree and turned to the current joint angles; with
  commanded targets (deploy, deploy logs) a translucent second hand shows ``q_target``;
* each taxel as a dot coloured and sized by its force and a segment along the force, each
  active module's CoP as a yellow arrow ending at its point (:mod:`.markers`, :mod:`.touch`);
* a per-module CoP force trace ``|F|`` over the last ``trace_seconds``;
* the stream's rate, rejects and staleness (age of the newest frame), the viewer's own rate,
  the active modules with force and point, and for a replay a time slider (row), pause and
  speed; for deploy, the policy observation's contact entries.

Threading: :meth:`Viewer.start` runs one daemon thread that, ``fps`` times a second, takes
``source.latest()`` (non-blocking), computes the view and sends the changes; nothing here
waits on the source, so a control loop filling the source's buffer is never held up by the
page (it shares only the interpreter: see ``benchmarks/viz_deploy_latency.py``).
"""

from __future__ import annotations

import logging
import math
import threading
import time

import numpy as np

from .kinematics import HandKinematics, _icosphere, geom_mesh
from .markers import MarkerStyle
from .sources import ReplaySource, Snapshot, ViewSource
from .timeline import Trace
from .touch import TouchModel

__all__ = ["Viewer", "FINGERTIPS", "SPEEDS"]

log = logging.getLogger(__name__)

FINGERTIPS = ("index_tip", "middle_tip", "ring_tip", "thumb_tip")
SPEEDS = ("0.1", "0.25", "0.5", "1", "2", "4")
_TRACE_COLORS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
                 "#bcbd22", "#17becf")
_COP_RGB = (255, 215, 0)
#: the page's first view: the palmar side (+x) of the hand, from the ring side, slightly above
DEFAULT_CAMERA = ((0.24, -0.12, 0.14), (0.0, 0.0, 0.06))


def _is_contact(entry: str) -> bool:
    """Whether an observation entry (``q/index_0``, ``t-1/prev_action/...``, ``cop/...``) is touch."""
    parts = entry.split("/")
    if parts[0].startswith("t-"):
        parts = parts[1:]
    return parts[0] not in ("q", "prev_action")


def _node(name: str) -> str:
    return name.replace("/", ":")


class _BodyFrames:
    """The scene frames of one drawn hand; :meth:`set` sends only the local positions and
    rotations that changed (by more than ``tol``) since the last call, so a joint motion costs
    one rotation per moved link and the fixed pads cost nothing."""

    def __init__(self, frames: list, tol: float = 1e-7):
        self.frames, self.tol = frames, tol
        self._pos = self._wxyz = None

    def set(self, pose) -> int:
        pos, wxyz = pose.local_pos, pose.local_wxyz
        moved_p = np.ones(len(pos), bool) if self._pos is None else np.abs(pos - self._pos).max(-1) > self.tol
        moved_r = np.ones(len(pos), bool) if self._wxyz is None else np.abs(wxyz - self._wxyz).max(-1) > self.tol
        for i in np.nonzero(moved_p)[0]:
            self.frames[i].position = pos[i]
        for i in np.nonzero(moved_r)[0]:
            self.frames[i].wxyz = wxyz[i]
        self._pos, self._wxyz = pos.copy(), wxyz.copy()
        return int(moved_p.sum() + moved_r.sum())


class Viewer:
    """A viser page showing ``source`` (module docstring).

    Args:
        source: where frames come from.
        host, port: where the page is served (``port=0``: any free port; read :attr:`port`).
        fps: page updates per second (> 0).
        trace_seconds: length of the force traces (s).
        trace_modules: modules with a force trace (default the four fingertips).
        model: ``MjModel`` of the hand or a scene with it (default the bare hand).
        style: marker scales.
        obs_names: the observation's entry names (deploy: the sidecar's layout) to label it.
        method: CoP method (``"paper"`` or ``"refined"``).
        camera: the page's initial ``(position, look_at)`` in W (m); default a view of the palmar side.
    """

    def __init__(self, source: ViewSource, *, host: str = "127.0.0.1", port: int = 8080, fps: float = 20.0,
                 trace_seconds: float = 5.0, trace_modules=FINGERTIPS, model=None, style: MarkerStyle | None = None,
                 obs_names=None, method: str = "paper", camera=None):
        import viser

        if not isinstance(source, ViewSource):
            raise ValueError(f"source: expected a ViewSource, got {type(source).__name__}")
        if not (isinstance(fps, (int, float)) and math.isfinite(fps) and fps > 0):
            raise ValueError(f"fps: expected a finite number > 0, got {fps!r}")
        self.source, self.fps = source, float(fps)
        try:
            cam = DEFAULT_CAMERA if camera is None else np.asarray(camera, dtype=np.float64)
        except (TypeError, ValueError):
            cam = None
        if cam is None or np.shape(cam) != (2, 3) or not np.all(np.isfinite(cam)):
            raise ValueError(f"camera: expected ((x, y, z), (x, y, z)) position and look-at point, got {camera!r}")
        self._camera = tuple(tuple(map(float, c)) for c in cam)
        self.kin = HandKinematics(model)
        self.touch = TouchModel(style, method=method)
        unknown = [m for m in trace_modules if m not in self.touch.modules]
        if unknown or not trace_modules:
            raise ValueError(f"trace_modules: expected names from {list(self.touch.modules)}, got unknown {unknown}")
        self.trace_modules = tuple(trace_modules)
        self._trace_rows = np.array([self.touch.modules.index(m) for m in self.trace_modules])
        self.trace = Trace(len(self.trace_modules), trace_seconds)
        self.obs_names = None if obs_names is None else list(obs_names)
        self.server = viser.ViserServer(host=host, port=port, verbose=False)
        self.host, self.port = host, self.server.get_port()
        self.frames = 0  # page updates sent
        self.errors = 0
        self.last_view = None
        self.last_snapshot: Snapshot | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._times: list[float] = []
        self._last_q = None
        self._last_slow = 0.0
        self._ghost = None
        self._build_scene()
        self._build_gui()

    @property
    def url(self) -> str:
        host = "127.0.0.1" if self.host in ("0.0.0.0", "") else self.host
        return f"http://{host}:{self.port}"

    # scene --------------------------------------------------------------------------------
    def _add_hand(self, root: str, opacity: float | None) -> "_BodyFrames":
        """The hand's bodies as nested scene frames (the kinematic tree) holding their geoms."""
        sc = self.server.scene
        paths: list[str] = []
        for b, name in enumerate(self.kin.body_names):
            a = self.kin.parents[b]
            paths.append(f"{paths[a] if a >= 0 else root}/{_node(name)}")
        frames = [sc.add_frame(path, show_axes=False) for path in paths]
        for g in self.kin.geoms:
            name = f"{paths[g.body]}/{_node(g.name)}"
            rgb = tuple(int(round(255 * c)) for c in g.rgba[:3])
            op = opacity if opacity is not None else (None if g.rgba[3] >= 1 else float(g.rgba[3]))
            if g.kind == "box":
                sc.add_box(name, dimensions=tuple(2 * g.size), color=rgb, position=tuple(g.pos), wxyz=tuple(g.wxyz),
                           opacity=op)
            else:
                v, f = geom_mesh(g)
                sc.add_mesh_simple(name, v.astype(np.float32), f, color=rgb, position=tuple(g.pos),
                                   wxyz=tuple(g.wxyz), opacity=op)
        return _BodyFrames(frames)

    def _build_scene(self) -> None:
        sc = self.server.scene
        sc.set_up_direction("+z")
        cam = self.server.initial_camera
        cam.position, cam.look_at = self._camera
        self._bodies = self._add_hand("/hand", None)
        pose = self.kin.pose(None)
        self._bodies.set(pose)
        T = self.touch.num_taxels
        view = self.touch.compute(np.zeros((T, 3)), pose)
        v, f = _icosphere(1)
        self._dots = sc.add_batched_meshes_simple(
            "/touch/taxels", v.astype(np.float32), f, batched_wxyzs=np.tile([1.0, 0, 0, 0], (T, 1)),
            batched_positions=view.taxels.positions, batched_scales=view.taxels.radii,
            batched_colors=view.taxels.colors, lod="off", cast_shadow=False, receive_shadow=False)
        self._segments = sc.add_line_segments("/touch/taxel_forces", view.taxels.segments.astype(np.float32),
                                              np.repeat(view.taxels.colors[:, None], 2, 1), thickness=0.0006)
        self._cop = sc.add_arrows("/touch/cop", np.zeros((1, 2, 3), np.float32) + [[[0, 0, 0], [0, 0, 1e-4]]],
                                  _COP_RGB, shaft_radius=0.0009, head_radius=0.0022, head_length=0.005, visible=False)
        self._last_q = pose.q

    def _build_gui(self) -> None:
        gui = self.server.gui
        self._status = gui.add_markdown("waiting for the first frame …")
        series = [{"label": "t (s)"}] + [{"label": m, "stroke": _TRACE_COLORS[i % len(_TRACE_COLORS)], "width": 1.5}
                                        for i, m in enumerate(self.trace_modules)]
        self._plot = gui.add_uplot(tuple(np.zeros(2) for _ in series), tuple(series), title="CoP force |F| (N)",
                                   scales={"x": {"time": False, "auto": False, "range": [-self.trace.seconds, 0.0]},
                                           "y": {"auto": True}}, aspect=1.6)
        self._contacts = gui.add_markdown("")
        self._obs_md = gui.add_markdown("") if self.obs_names is not None else None
        self._slider = None
        if isinstance(self.source, ReplaySource):
            tl = self.source.timeline
            with gui.add_folder("Replay"):
                self._slider = gui.add_slider("row", min=0, max=max(1, len(tl) - 1), step=1, initial_value=0)
                self._pause = gui.add_checkbox("paused", initial_value=tl.paused)
                self._speed = gui.add_dropdown("speed", SPEEDS, initial_value="1")
                self._time_md = gui.add_markdown("")

            @self._slider.on_update
            def _(event) -> None:
                if event.client_id is not None:  # the page moved it (not the viewer's own update)
                    tl.seek_index(int(min(self._slider.value, len(tl) - 1)), self.source.clock())

            @self._pause.on_update
            def _(event) -> None:
                now = self.source.clock()
                tl.pause(now) if self._pause.value else tl.resume(now)

            @self._speed.on_update
            def _(event) -> None:
                tl.set_speed(float(self._speed.value), self.source.clock())

    # the update loop ----------------------------------------------------------------------
    def update(self) -> bool:
        """One page update from ``source.latest()``; False when there was no frame yet."""
        snap = self.source.latest()
        if snap is None:
            self._slow_update(None)
            return False
        q = self._last_q if snap.q is None else snap.q
        pose = self.kin.pose(q)
        view = self.touch.compute(snap.forces, pose)
        with self.server.atomic():
            if snap.q is not None and not np.array_equal(snap.q, self._last_q):
                self._bodies.set(pose)
                self._last_q = np.array(snap.q, copy=True)
            if snap.q_target is not None:
                if self._ghost is None:
                    self._ghost = self._add_hand("/target", 0.25)
                self._ghost.set(self.kin.pose(snap.q_target))
            t = view.taxels
            self._dots.batched_positions = t.positions.astype(np.float32)
            self._dots.batched_scales = t.radii.astype(np.float32)
            self._dots.batched_colors = t.colors
            self._segments.points = t.segments.astype(np.float32)
            self._segments.colors = np.repeat(t.colors[:, None], 2, 1)
            if len(view.cop.rows):
                self._cop.points = view.cop.arrows.astype(np.float32)
                self._cop.visible = True
            else:
                self._cop.visible = False
        now = time.monotonic()
        self.trace.add(now, view.module_force[self._trace_rows])
        self.last_view, self.last_snapshot = view, snap
        self.frames += 1
        self._times = [x for x in self._times if now - x <= 2.0] + [now]
        self._slow_update(view)
        return True

    def _slow_update(self, view) -> None:
        """Text and the trace, at most 4 times a second."""
        now = time.monotonic()
        if now - self._last_slow < 0.25:
            return
        self._last_slow = now
        st = self.source.status()
        ts = self._times
        page_rate = (len(ts) - 1) / (ts[-1] - ts[0]) if len(ts) > 1 and ts[-1] > ts[0] else 0.0
        age = st.get("age_s", float("nan"))
        age_txt = "no frame" if not math.isfinite(age) else f"{age * 1e3:.0f} ms"
        stale = " **STALE**" if st.get("stale") else ""
        extra = "".join(f" · {k} {st[k]}" for k in ("dropped", "missed", "ticks", "held") if k in st)
        self._status.content = (f"**{self.source.label}**  \nstream {st.get('rate_hz', 0.0):.1f} Hz · rejected "
                                f"{st.get('rejected', 0)} · age {age_txt}{stale}{extra}  \npage {page_rate:.1f} Hz")
        t, v = self.trace.arrays()
        if len(t) >= 2:
            self._plot.data = (t, *[v[:, j] for j in range(v.shape[1])])
        if view is not None:
            rows = [f"| {self.touch.modules[m]} | {view.module_force[m]:.2f} | "
                    + ", ".join(f"{1e3 * x:.1f}" for x in view.cop_point[m]) + " |" for m in view.cop.rows]
            self._contacts.content = ("| module | \\|F\\| N | point mm (S) |\n|---|---|---|\n" + "\n".join(rows)
                                      if rows else "no contact")
        if self._obs_md is not None and self.last_snapshot is not None and self.last_snapshot.obs is not None:
            self._obs_md.content = self._obs_text(self.last_snapshot.obs)
        if self._slider is not None:
            tl = self.source.timeline
            self._slider.value = int(st.get("row", 0))
            self._time_md.content = f"t = {st.get('time_s', 0.0):.2f} / {tl.duration:.2f} s"

    def _obs_text(self, obs) -> str:
        names = self.obs_names or []
        rows = [(n, float(x)) for n, x in zip(names, np.asarray(obs).ravel()) if _is_contact(n)]
        body = "\n".join(f"| {n} | {x:+.3f} |" for n, x in rows[:48])
        return "**policy input (contact)**\n\n| entry | value |\n|---|---|\n" + body if rows else ""

    def _loop(self) -> None:
        period = 1.0 / self.fps
        next_t = time.monotonic()
        while not self._stop.is_set():
            try:
                self.update()
            except Exception:  # a bad frame must not kill the page; counted and logged
                self.errors += 1
                if self.errors <= 3:
                    log.exception("viz: update failed")
            next_t += period
            delay = next_t - time.monotonic()
            if delay < -period:
                next_t = time.monotonic()
            self._stop.wait(max(0.0, delay))

    def start(self) -> "Viewer":
        """Update the page from a daemon thread; returns ``self``."""
        if self._thread is not None:
            raise RuntimeError("Viewer.start: already started")
        self._thread = threading.Thread(target=self._loop, name="copskin-viz", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop updating, close the server and the source."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(5.0)
            self._thread = None
        self.server.stop()
        self.source.close()

    def __enter__(self) -> "Viewer":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()
