"""Rendering the simulated Allegro hand with XELA pads offscreen (``copskin hand --render``,
:mod:`copskin.cli.hand`).

The picture of :func:`render_presses`: the hand held at a pose, the pads coloured by module
type (phalanx patches blue, palm green, curved tips orange; a pad that reports contact turns
red), and, for the pressed pose, one probe per pressed module with its simulated CoP drawn as
an arrow at the CoP point (length ∝ force, 3 cm per newton, pointing into the pad along the
force on it). Offscreen rendering needs a GL backend: ``MUJOCO_GL=egl`` or ``osmesa``
(:func:`gl_backend_error` says whether one works); on Debian the packages ``libegl1`` /
``libosmesa6`` provide them.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from copskin.robot.allegro import pad_geom_names
from copskin.sim import probe

__all__ = ["render_presses", "gl_backend_error", "PRESS_TARGETS"]

#: the presses drawn by default: a tip, a phalanx patch, the thumb tip and a palm patch
PRESS_TARGETS = (("index_tip", 0.0, 0.0, 1.0), ("middle_proximal_b", 0.0, 0.0, 1.5),
                 ("ring_middle", 0.0, 0.0, 1.0), ("thumb_tip", 0.0, 0.2, 1.0), ("palm_1", 0.0, 0.0, 2.0))
_ACTIVE_RGBA = (0.9, 0.15, 0.1, 1.0)


def gl_backend_error() -> str | None:
    """``None`` if an offscreen GL context can be made in this process, else the reason."""
    try:
        import mujoco

        ctx = mujoco.GLContext(16, 16)
        ctx.make_current()
        ctx.free()
        return None
    except Exception as exc:  # no display, no EGL/OSMesa library, ...
        return f"no offscreen GL backend (MUJOCO_GL={os.environ.get('MUJOCO_GL', '')!r}): {exc}"


def _add_arrow(scene, start, end, width, rgba) -> None:
    import mujoco

    if scene.ngeom >= scene.maxgeom:
        return
    g = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_ARROW, np.zeros(3), np.zeros(3), np.eye(3).ravel(),
                        np.asarray(rgba, np.float32))
    mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_ARROW, width, np.asarray(start, float), np.asarray(end, float))
    # measured with mujoco 4.0.1: an arrow renders at half its size[2] (checked by eye against a
    # marker at `end`), so double it to make the head touch `end`
    g.size[2] *= 2.0
    scene.ngeom += 1


def _add_sphere(scene, pos, radius, rgba) -> None:
    import mujoco

    if scene.ngeom >= scene.maxgeom:
        return
    g = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_SPHERE, np.array([radius, 0, 0]), np.asarray(pos, float),
                        np.eye(3).ravel(), np.asarray(rgba, np.float32))
    scene.ngeom += 1


def render_presses(path: Path, targets=PRESS_TARGETS, size=(960, 720), azimuth=205.0, elevation=-12.0):
    """Simulate ``targets`` (see :func:`copskin.sim.probe.press`), draw and save a PNG.

    Returns the rows of :meth:`~copskin.sim.probe.PressResult.row` (empty without targets)."""
    import matplotlib.image
    import mujoco

    targets = list(targets)
    if targets:
        res = probe.press(targets)
        model, data = res.model, res.batch.get_data(0)
        rows = [res.row(i) for i in range(len(targets))]
    else:
        res, rows = None, []
        model = probe.compile_model(probe.probe_spec())
        data = mujoco.MjData(model)
        for j, q in zip(probe.JOINT_NAMES, probe.HOLD_POSE):
            data.qpos[model.jnt_qposadr[model.joint(j).id]] = q
    model = model.__copy__() if hasattr(model, "__copy__") else model
    model.geom_rgba[model.geom("probe/tip").id, 3] = 0.0  # probes are drawn per press below
    if res is not None:
        for r in rows:
            if r["active"]:
                for g in pad_geom_names(r["module"]):
                    model.geom_rgba[model.geom(g).id] = _ACTIVE_RGBA
    model.vis.global_.offwidth = max(int(size[0]), model.vis.global_.offwidth)
    model.vis.global_.offheight = max(int(size[1]), model.vis.global_.offheight)
    model.vis.headlight.ambient[:] = (0.35, 0.35, 0.35)
    model.vis.headlight.diffuse[:] = (0.75, 0.75, 0.75)
    mujoco.mj_forward(model, data)
    cam = mujoco.MjvCamera()
    cam.lookat[:] = (0.0, 0.01, 0.02)
    cam.distance, cam.azimuth, cam.elevation = 0.44, float(azimuth), float(elevation)
    with mujoco.Renderer(model, int(size[1]), int(size[0])) as renderer:
        renderer.update_scene(data, camera=cam)
        scene = renderer.scene
        if res is not None:
            k_of = {m: i for i, m in enumerate(res.modules)}
            for i, p in enumerate(res.presses):
                k = k_of[p.module]
                if res.contact.active[i, k]:
                    point_w = res.contact.point_w[i, k]
                    force_w = res.contact.force_w[i, k]
                    _add_arrow(scene, point_w - 0.03 * force_w, point_w, 0.002, (1.0, 0.9, 0.1, 1.0))
                    _add_sphere(scene, point_w, 0.0015, (0.1, 1.0, 0.2, 1.0))
                    # the probe sphere (radius 4 mm) rests on the pad at the contact point
                    _add_sphere(scene, point_w - 0.004 * p.n_w, 0.004, (0.85, 0.1, 0.1, 0.35))
        img = renderer.render()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp.png")
    matplotlib.image.imsave(tmp, img)
    os.replace(tmp, path)
    return rows
