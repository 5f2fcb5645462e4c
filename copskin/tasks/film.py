"""Filming a task: the camera, one frame of an environment, a video file (``copskin env --video``).

The video (MP4 through imageio-ffmpeg, the ``video`` extra) shows environment 0 at the control
rate; a ``.gif`` name writes a GIF, and without an ffmpeg backend the frames go to a PNG strip
next to the requested name. Offscreen rendering needs a GL backend (``MUJOCO_GL=egl`` or
``osmesa``).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

__all__ = ["camera", "render_frames", "write_video"]


def camera(task):
    """The camera that films environment 0: the task's own (``task.camera(0)``) when it has one,
    else one looking at the balance plate (or the hand's base)."""
    import mujoco

    if callable(getattr(task, "camera", None)):  # a task that knows where to look (insertion)
        return task.camera(0)
    cam = mujoco.MjvCamera()
    if hasattr(task, "plate_default"):
        cam.lookat[:] = task.plate_default.numpy()
    else:
        cam.lookat[:] = task.backend.read("xpos")[0, 1].numpy()
    cam.distance, cam.azimuth, cam.elevation = 0.42, 135.0, -30.0
    return cam


def render_frames(task, renderer, cam, env: int = 0) -> np.ndarray:
    """One RGB frame ``(H, W, 3)`` uint8 of environment ``env``."""
    _, data = task.render_data(env)  # poses from env's own model (hand tilt); sizes are shared
    renderer.update_scene(data, camera=cam)
    return renderer.render().copy()


def write_video(frames: list[np.ndarray], path: Path, fps: float) -> Path:
    """Write ``frames`` to ``path`` (mp4 via imageio-ffmpeg, or gif) through a temporary file;
    without imageio or ffmpeg, a PNG strip ``<stem>_strip.png`` instead. Returns the path written."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        import imageio.v2 as imageio

        tmp = path.with_name(f".{path.stem}.tmp{path.suffix}")
        if path.suffix.lower() == ".gif":
            imageio.mimsave(tmp, frames, duration=1.0 / fps, loop=0)
        else:
            imageio.mimsave(tmp, frames, fps=fps, codec="libx264", quality=7, macro_block_size=8)
        os.replace(tmp, path)
        return path
    except (ImportError, RuntimeError, OSError, ValueError) as exc:
        import matplotlib.image

        strip_path = path.with_name(path.stem + "_strip.png")
        pick = frames[:: max(1, len(frames) // 8)][:8]
        strip = np.concatenate(pick, axis=1)
        tmp = strip_path.with_name(strip_path.name + ".tmp.png")
        matplotlib.image.imsave(tmp, strip)
        os.replace(tmp, strip_path)
        print(f"video encoding unavailable ({exc}); wrote a PNG strip {strip_path}")
        return strip_path
