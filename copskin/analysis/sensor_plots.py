"""Figures of the XELA modules of the hand and of a CoP press (``copskin sensors --plot DIR``,
:mod:`copskin.cli.sensors`).

Figures (PNG, matplotlib Agg; all geometry in each module's sensor frame ``S``, drawn in mm):

* ``modules.png`` — the three XELA module types (4×4 patch, 4×6 palm, curved tip) in 3D:
  taxel positions, inward normals ``n_i`` as arrows ending at the taxel, labels ``k``;
* ``hand_modules.png`` — the taxel layout (x–y, k labels) of all 18 modules by name;
* ``cop.png`` — a press on the fingertip: taxel forces from ``cop_to_taxels`` and the CoP
  recovered by both ``CoPModel`` methods.

Arrows show forces *acting on the link* and end at their point of application, so a press
points into the skin. matplotlib is imported inside the functions.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from copskin.tactile import xela, xela_tip
from copskin.tactile.cop import CoPModel
from copskin.tactile.geometry import SensorArray

__all__ = ["module_table", "plot_module", "plot_cop", "plot_modules",
           "plot_hand_modules", "plot_cop_demo", "tip_surface_mesh"]

MM = 1e3


def module_table(hand: dict[str, SensorArray] | None = None) -> list[tuple[str, str, str, int, float]]:
    """Rows ``(name, id, model, taxels, pitch in mm)`` of the right hand's modules."""
    hand = xela.allegro_right() if hand is None else hand
    return [(n, a.module_id, a.model, a.num_taxels, a.pitch * MM) for n, a in hand.items()]


def _np(x: Any) -> np.ndarray:
    if hasattr(x, "detach"):
        x = x.detach().cpu().numpy()
    return np.asarray(x, dtype=np.float64)


def _equal_aspect(ax, pts_mm: np.ndarray) -> None:
    lo, hi = pts_mm.min(0), pts_mm.max(0)
    span = np.maximum(hi - lo, 1e-9)
    ax.set_box_aspect(tuple(np.maximum(span, 0.15 * span.max())))
    pad = 0.08 * span.max()
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - pad, hi[1] + pad)
    ax.set_zlim(lo[2] - pad, hi[2] + pad)
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_zlabel("z (mm)")


def tip_surface_mesh(params=None, num: int = 25) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(X, Y, Z)`` ``(num, num)`` grids (mm) on the fitted fingertip surface ``Q = 1``
    (:mod:`copskin.tactile.xela_tip`): ``x = a s cos t``, ``z = z0 + c s sin t`` with
    ``s = sqrt(1 − (max(y − y0, 0)/b)²)``, for y from 0 to ``y0 + 0.97 b``."""
    a, c, z0, y0, b = xela_tip.TIP_SURFACE if params is None else params
    t = np.linspace(0.05, np.pi - 0.05, num)
    y = np.linspace(0.0, y0 + 0.97 * b, num)
    s = np.sqrt(1.0 - (np.maximum(y - y0, 0.0) / b) ** 2)
    T, Y = np.meshgrid(t, y)
    S = s[:, None]
    return a * S * np.cos(T) * MM, Y * MM, (z0 + c * S * np.sin(T)) * MM


def plot_module(ax, array: SensorArray, arrow: float | None = None, labels: bool = True) -> None:
    """Draw ``array`` on a 3D axes: taxels, inward normals (length ``arrow`` m, default 0.6
    pitch) ending at each taxel, and the index ``k`` next to it (mm); the fitted surface as
    a light wireframe for the curved tip."""
    if array.model == xela.MODEL_TIP:
        ax.plot_wireframe(*tip_surface_mesh(), color="0.75", linewidth=0.4)
    p = array.positions_np * MM
    n = array.normals_np
    length = (0.6 * array.pitch if arrow is None else arrow) * MM
    tail = p - length * n
    ax.scatter(*p.T, s=18, c="tab:blue", depthshade=False)
    ax.quiver(*tail.T, *(length * n).T, color="tab:red", linewidth=0.8, arrow_length_ratio=0.3)
    if labels:
        for k, q in enumerate(p - 0.35 * length * n):
            ax.text(*q, str(k), fontsize=6, color="k")
    _equal_aspect(ax, np.concatenate([p, tail]))
    ax.set_title(f"{array.name} [{array.model}] {array.num_taxels} taxels, "
                 f"pitch {array.pitch * MM:.3f} mm", fontsize=8)


def plot_cop(ax, array: SensorArray, taxel_forces: Any, result: Any = None, *,
             scale: float | None = None, label: str = "CoP", color: str = "tab:green",
             draw_taxels: bool = True, marker: str = "x", linewidth: float = 1.8) -> float:
    """Draw taxel forces and, if given, a CoP estimate on a 3D axes (sensor frame, mm).

    Args:
        array: the module geometry.
        taxel_forces: ``(N, 3)`` forces in ``S`` (N), torch or numpy; arrow ``i`` ends at
            ``p_i`` and has length ``scale · f_i``.
        result: an object with ``.force (3,)`` and ``.point (3,)`` (a ``CoPResult`` of one
            sample), drawn as a cross at the point and an arrow ending there; skipped when
            its ``.active`` is False.
        scale: arrow length per newton (m/N); default: the CoP arrow 3 pitches long, or the
            largest taxel arrow 1.2 pitches, whichever is shorter.
        draw_taxels: draw the taxel arrows (False to overlay a second estimate).
        marker, linewidth: style of the CoP cross and arrow.

    Returns the scale used (m/N), so several calls can share it.
    """
    f = _np(taxel_forces)
    if f.shape != (array.num_taxels, 3):
        raise ValueError(f"plot_cop taxel_forces: expected shape ({array.num_taxels}, 3), got {f.shape}")
    fc = pc = None
    if result is not None:
        fc, pc = _np(result.force), _np(result.point)
        if fc.shape != (3,) or pc.shape != (3,):
            raise ValueError(f"plot_cop result: expected force and point of shape (3,), got "
                             f"{fc.shape} and {pc.shape}")
        active = getattr(result, "active", True)
        if not bool(_np(active).all()):
            fc = pc = None
    if scale is None:
        fmax = float(np.linalg.norm(f, axis=1).max())
        cands = [1.2 * array.pitch / fmax] if fmax > 0 else []
        if fc is not None and np.linalg.norm(fc) > 0:
            cands.append(3.0 * array.pitch / float(np.linalg.norm(fc)))
        scale = min(cands) if cands else 1.0
    p = array.positions_np * MM
    pts = [p]
    if draw_taxels:
        v = f * scale * MM
        ax.scatter(*p.T, s=6, c="0.6", depthshade=False)
        ax.quiver(*(p - v).T, *v.T, color="tab:blue", linewidth=0.8, arrow_length_ratio=0.25)
        pts.append(p - v)
    if fc is not None:
        q, v = pc * MM, fc * scale * MM
        ax.scatter(*q, marker=marker, s=60 if marker == "x" else 160, c=color, depthshade=False,
                   label=label)
        ax.quiver(*(q - v), *v, color=color, linewidth=linewidth, arrow_length_ratio=0.2)
        pts += [q[None], (q - v)[None]]
    _equal_aspect(ax, np.concatenate(pts))
    return float(scale)


def plot_modules(path: str | Path) -> Path:
    """Write ``modules.png``-style figure of the three module types to ``path``."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(17, 6))
    for j, arr in enumerate((xela.patch4x4(), xela.palm4x6(), xela.fingertip())):
        ax = fig.add_subplot(1, 3, j + 1, projection="3d")
        plot_module(ax, arr)
        ax.view_init(elev=35 if j < 2 else 18, azim=-60 if j < 2 else -105)
    fig.suptitle("XELA uSkin modules (sensor frame S); red: inward normals n_i; labels: taxel k = vendor number − 1")
    fig.tight_layout()
    return _save(fig, path)


def plot_hand_modules(path: str | Path) -> Path:
    """Write the x–y taxel layout of all 18 modules, one panel each, to ``path``."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    hand = xela.allegro_right()
    rows = [[n for n in hand if n.startswith(f)] for f in ("index", "middle", "ring", "thumb", "palm")]
    fig, axes = plt.subplots(5, 4, figsize=(13, 15))
    for r, names in enumerate(rows):
        for c in range(4):
            ax = axes[r, c]
            if c >= len(names):
                ax.axis("off")
                continue
            a = hand[names[c]]
            p = a.positions_np * MM
            sc = ax.scatter(p[:, 0], p[:, 1], c=p[:, 2], cmap="cool", s=90,
                            vmin=p[:, 2].min() - 1e-6, vmax=p[:, 2].max() + 1e-6)
            for k, q in enumerate(p):
                ax.annotate(str(k), q[:2], fontsize=6, ha="center", va="center", color="k")
            ax.set_aspect("equal")
            ax.margins(0.12)
            ax.set_title(f"{a.name} [{a.module_id}] {a.model}, {a.num_taxels}", fontsize=9)
            ax.set_xlabel("x (mm)", fontsize=7)
            ax.set_ylabel("y (mm)", fontsize=7)
            ax.tick_params(labelsize=6)
            if a.model == xela.MODEL_TIP:
                fig.colorbar(sc, ax=ax, shrink=0.7).set_label("z (mm)", fontsize=7)
    fig.suptitle("Right-hand XELA modules: taxel layout in each module frame (labels k, colour z)")
    fig.tight_layout()
    return _save(fig, path)


def plot_cop_demo(path: str | Path) -> Path:
    """Write a fingertip press figure: taxel forces from ``cop_to_taxels`` and the CoP
    recovered by the ``paper`` and ``refined`` methods."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import torch

    tip = xela.fingertip("index_tip", "13")
    k = 12  # press near vendor taxel 13, slightly off-taxel, 1.5 N normal + 0.4 N shear,
    # on the model's taxel surface
    point = tip.project_to_surface(torch.as_tensor(tip.positions_np[k] + [1.5e-3, 2.0e-3, 0.0]))
    n = tip.normals.new_tensor(tip.normals_np[k])
    shear = torch.tensor([1.0, 0.0, 0.0], dtype=n.dtype)
    shear = shear - (shear @ n) * n
    force = 1.5 * n + 0.4 * shear / torch.linalg.norm(shear)
    true = type("Press", (), {"force": force, "point": point, "active": True})()
    with torch.no_grad():
        forces = CoPModel(tip).cop_to_taxels(force, point)
        results = {m: CoPModel(tip, method=m).taxels_to_cop(forces) for m in ("paper", "refined")}
    fig = plt.figure(figsize=(12, 6))
    for j, (elev, azim) in enumerate(((30, -50), (12, -95))):
        ax = fig.add_subplot(1, 2, j + 1, projection="3d")
        ax.plot_wireframe(*tip_surface_mesh(), color="0.85", linewidth=0.3)
        s = plot_cop(ax, tip, forces, true, label="applied", color="0.55", marker="+", linewidth=4.0)
        for method, color in (("paper", "tab:orange"), ("refined", "tab:green")):
            res = results[method]
            err = float(torch.linalg.norm(res.point - point)) * MM
            plot_cop(ax, tip, forces, res, scale=s, label=f"{method} (point error {err:.2f} mm)",
                     color=color, draw_taxels=False)
        ax.view_init(elev=elev, azim=azim)
        if j == 0:
            ax.legend(fontsize=8, loc="upper left")
    fig.suptitle("Fingertip press, 1.5 N normal + 0.4 N shear: taxel forces (blue, cop_to_taxels) "
                 "and the CoP recovered by taxels_to_cop")
    fig.tight_layout()
    return _save(fig, path)


def _save(fig, path: str | Path) -> Path:
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)
    return path
