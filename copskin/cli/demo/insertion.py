"""The insertion stage of ``copskin demo``: six stored grasps carried into their holes.

One batch of 12 environments: the six shapes aligned with their holes (yaw 0) and the six
turned by half their symmetry period, the largest misalignment a head can have (the circle by
1 rad), every one held by its stored grasp (contact and friction only), the hand lowered at
1 cm/s on the scripted lift (:mod:`copskin.tasks.insertion_script`), in the task's default hole
(8 mm lead-in) and chamfered heads. Reported per environment: the shape, the yaw, whether the
peg reached the goal (head bottom within ``goal_eps`` = 3 mm of the floor) while held, when,
the closest approach, and the yaw still off at the end. Expected (tested,
``tests/tasks/test_insertion_demo.py``): every aligned peg and the turned circle succeed; so does
the turned hexagon, *without* turning in (≈ 27° of its 30° still off): its head turned 30°
overlaps the hole by only 0.7 mm (vertex 15 mm, the hole's inradius 14.3 mm), and at the goal
height its shoulder (8 mm above the tip) is 2 mm up in the lead-in's funnel, which is 2.7 mm
wider there than the hole, so the goal test is met with the shoulder still in the funnel (with
``lead_in=0`` the chamfer turns it only ~6° and the hand's push squeezes it through ~0.8 mm of
MuJoCo's soft wall contact). The other four turned heads overlap the hole by 3.8–9.9 mm and
stop in the funnel or on the rim, still misaligned. With an offscreen GL backend
``insertion_shapes.png`` (the six pegs over their holes at reset) goes to ``out_dir``.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

from copskin import tasks
from copskin.sim.render import gl_backend_error

from copskin.tasks import shapes as S

__all__ = ["demo_stage"]


def demo_stage(out_dir, console=None, render: bool = True) -> list[dict]:
    """Run the stage (module docstring); returns one row per environment."""
    os.environ.setdefault("MUJOCO_GL", "egl")  # before MuJoCo loads, for the render
    import torch

    from copskin.tasks.insertion_script import run_scripted

    torch.set_num_threads(1)
    rows = []
    envs = {}
    for turned in (False, True):
        env = tasks.make("insertion", 6, "cop", 0, shape="all", randomize=False, hand_lift=True,
                         peg_yaw=(0.0, 0.0))
        yaw = [(S.SYMMETRY[s] / 2 if S.SYMMETRY[s] else 1.0) if turned else 0.0 for s in S.SHAPES]
        if turned:  # set each environment's yaw about the peg's own axis, then settle as a reset does
            from copskin.tasks.quat import quat_mul_t, rpy_quat_t

            z = torch.zeros(6, dtype=torch.float64)
            q = env.backend.qpos[:, env.qa + 3:env.qa + 7]
            q[:] = quat_mul_t(q.clone(), rpy_quat_t(z, z, torch.tensor(yaw, dtype=torch.float64)))
            env.backend.forward()
            env._refresh_contact()
        envs[turned] = env
        res = run_scripted(env, seconds=5.0, speed=0.01)
        for i, s in enumerate(S.SHAPES):
            rows.append({"shape": s, "yaw_deg": math.degrees(yaw[i]), "success": bool(res["success"][i]),
                         "time_s": float(res["time"][i]), "d_min_mm": 1e3 * float(res["d_min"][i]),
                         "yaw_end_deg": math.degrees(float(res["yaw_error"][i]))})
    if console is not None:
        from rich.table import Table

        t = Table(title="insertion: stored grasps lowered into their holes (1 cm/s, zero actions)")
        for c in ("shape", "yaw (deg)", "success", "time (s)", "closest (mm)", "yaw off at end (deg)"):
            t.add_column(c)
        for r in rows:
            t.add_row(r["shape"], f"{r['yaw_deg']:.0f}", "yes" if r["success"] else "no",
                      "-" if not r["success"] else f"{r['time_s']:.2f}", f"{r['d_min_mm']:.1f}",
                      f"{r['yaw_end_deg']:.0f}" if S.SYMMETRY[r["shape"]] else "-")
        console.print(t)
    if render:
        try:
            _render(envs[False], Path(out_dir))
        except Exception as exc:  # no usable GL context in this process
            if console is not None:
                console.print(f"insertion render skipped: {exc}")
    return rows


def _render(env, out: Path) -> None:
    if gl_backend_error() is not None:
        return
    import matplotlib.image
    import mujoco
    import numpy as np
    import torch

    imgs = []
    env._reset_idx(torch.arange(env.num_envs))
    model = env.model
    with mujoco.Renderer(model, 300, 300) as r:
        for i, s in enumerate(S.SHAPES):
            m_i, d_i = env.render_data(i)
            model.geom_rgba[:] = m_i.geom_rgba  # this simulation's visible shape
            r.update_scene(d_i, camera=env.camera(i))
            imgs.append(r.render())
    out.mkdir(parents=True, exist_ok=True)
    path = out / "insertion_shapes.png"
    tmp = path.with_name(path.name + ".tmp.png")
    matplotlib.image.imsave(tmp, np.concatenate(imgs, axis=1))
    os.replace(tmp, path)
