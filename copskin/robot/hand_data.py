"""Published numbers of the right Allegro hand (v4) with XELA skins, as plain data.

Source: ``reference/hardware.md`` §1 (kinematics, limits, masses, torque caps) and §2 (XELA
module placement). Frames: ``B`` is the palm (hand base) frame; every finger's joint ``k``
(``k = 0..3`` from the palm) sits at the origin of link ``k``; a finger's links extend along
their ``+z``; the palmar (pad) side of every finger link is ``+x``, as is the palm's.

Allegro numbering: finger joints j0..j3 (index 0–3, middle 4–7, ring 8–11), thumb j12..j15.
Here the thumb's links are ``thumb_link_0..3`` (Allegro ``link_12..15``). Units SI.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .spatial import rot_x, rpy

__all__ = ["HAND_CONTYPE", "FINGERS", "JOINT_NAMES", "FINGER_BASES", "LINK_OFFSETS", "JOINT_AXES", "JOINT_LIMITS",
           "LINK_MASSES", "PALM_MASS", "TORQUE_LIMITS", "TIP_OFFSET", "SKIN_RAISE", "LINK_BOX",
           "PALM_BOX", "link_name", "joint_name", "ModulePlacement", "MODULE_PLACEMENTS",
           "MODULE_ORDER", "DEG"]

DEG = math.pi / 180.0

#: the hand's collision bit (``contype``) on every hand geom: links, pads, tip shields
HAND_CONTYPE = 2

#: fingers in hardware order; joint names ``<finger>_<k>``
FINGERS: tuple[str, ...] = ("index", "middle", "ring", "thumb")
JOINT_NAMES: tuple[str, ...] = tuple(f"{f}_{k}" for f in FINGERS for k in range(4))

#: the XELA-covered hand raises each of index, middle, ring by 4 mm (j0→j1 becomes 0.0204 m).
#: hardware.md speaks of "each finger" with the j1 offset as its example; the thumb has no
#: j0→j1 offset of that kind and is left as published (a choice, see the module docstring).
SKIN_RAISE = 0.004


def link_name(finger: str, k: int) -> str:
    """Body name of link ``k`` of ``finger`` (``thumb_link_0`` is Allegro ``link_12``)."""
    return f"{finger}_link_{k}"


def joint_name(finger: str, k: int) -> str:
    return f"{finger}_{k}"


#: finger base (link 0 origin) in the palm frame: (position m, rotation 3×3)
FINGER_BASES: dict[str, tuple[np.ndarray, np.ndarray]] = {
    "index": (np.array([0.0, 0.0435, -0.001542]), rot_x(-5 * DEG)),
    "middle": (np.array([0.0, 0.0, 0.0007]), np.eye(3)),
    "ring": (np.array([0.0, -0.0435, -0.001542]), rot_x(5 * DEG)),
    "thumb": (np.array([-0.0182, 0.019333, -0.045987]), rpy(0.0, -95 * DEG, -90 * DEG)),
}

#: origin of link k (k = 1..3) in the frame of link k−1, and of the fingertip in link 3 (m)
_FINGER_OFFSETS = ((0.0, 0.0, 0.0164 + SKIN_RAISE), (0.0, 0.0, 0.054), (0.0, 0.0, 0.0384))
_THUMB_OFFSETS = ((-0.027, 0.005, 0.0399), (0.0, 0.0, 0.0177), (0.0, 0.0, 0.0514))
LINK_OFFSETS: dict[str, tuple[np.ndarray, ...]] = {
    f: tuple(np.array(o) for o in (_THUMB_OFFSETS if f == "thumb" else _FINGER_OFFSETS))
    for f in FINGERS
}
#: fingertip centre in link 3 (bare-hand tip sphere centre, radius 0.012 m)
TIP_OFFSET: dict[str, np.ndarray] = {f: np.array([0.0, 0.0, 0.0423 if f == "thumb" else 0.0267])
                                     for f in FINGERS}

#: joint axes in each link's own frame
JOINT_AXES: dict[str, tuple[tuple[float, float, float], ...]] = {
    f: (((-1.0, 0.0, 0.0), (0.0, 0.0, 1.0), (0.0, 1.0, 0.0), (0.0, 1.0, 0.0)) if f == "thumb"
        else ((0.0, 0.0, 1.0), (0.0, 1.0, 0.0), (0.0, 1.0, 0.0), (0.0, 1.0, 0.0)))
    for f in FINGERS
}

_FINGER_LIMITS = ((-0.47, 0.47), (-0.196, 1.61), (-0.174, 1.709), (-0.227, 1.618))
_THUMB_LIMITS = ((0.263, 1.396), (-0.105, 1.163), (-0.189, 1.644), (-0.162, 1.719))
#: joint limits (rad) by joint name
JOINT_LIMITS: dict[str, tuple[float, float]] = {
    joint_name(f, k): (_THUMB_LIMITS if f == "thumb" else _FINGER_LIMITS)[k]
    for f in FINGERS for k in range(4)
}

#: masses with XELA skins (kg); the thumb's last link carries its patch and curved tip
PALM_MASS = 0.4288
LINK_MASSES: dict[str, tuple[float, float, float, float]] = {
    "index": (0.0127, 0.0809, 0.0447, 0.0404),
    "middle": (0.0127, 0.0809, 0.0447, 0.0404),
    "ring": (0.0127, 0.0809, 0.0447, 0.0404),
    "thumb": (0.0176, 0.0127, 0.0457, 0.0753),
}

#: per-joint torque caps (N·m), derived from the driver's PWM limits
TORQUE_LIMITS: dict[str, float] = {
    **{joint_name(f, k): (0.31, 0.56, 0.38, 0.24)[k] for f in ("index", "middle", "ring") for k in range(4)},
    **{joint_name("thumb", k): (0.44, 0.34, 0.23, 0.23)[k] for k in range(4)},
}

#: collision boxes of the links: (centre in the link frame, half sizes), m. Fingers are
#: 19.6 mm palmar–dorsal (x) by 27.5 mm wide (y); the distal box stops where the curved
#: tip module starts (z = 16 mm fingers, 31.5 mm thumb).
_W, _T = 0.01375, 0.0098
LINK_BOX: dict[str, tuple[tuple[np.ndarray, np.ndarray], ...]] = {
    **{f: ((np.array([0, 0, 0.5 * (0.0164 + SKIN_RAISE)]), np.array([_T, _W, 0.5 * (0.0164 + SKIN_RAISE)])),
           (np.array([0, 0, 0.027]), np.array([_T, _W, 0.027])),
           (np.array([0, 0, 0.0192]), np.array([_T, _W, 0.0192])),
           (np.array([0, 0, 0.008]), np.array([_T, _W, 0.008])))
       for f in ("index", "middle", "ring")},
    "thumb": ((np.array([-0.0135, 0.0025, 0.02]), np.array([0.0175, 0.0137, 0.02])),
              (np.array([0, 0, 0.00885]), np.array([_T, _W, 0.00885])),
              (np.array([0, 0, 0.0257]), np.array([_T, _W, 0.0257])),
              (np.array([0, 0, 0.01575]), np.array([_T, _W, 0.01575]))),
}
#: palm collision box (centre, half sizes) in the palm frame
PALM_BOX = (np.array([-0.0093, 0.0, -0.0475]), np.array([0.0204, 0.0565, 0.0475]))


@dataclass(frozen=True)
class ModulePlacement:
    """Where one XELA module sits: its frame ``S`` in the frame of ``link`` (body name).

    ``rotation`` maps module coordinates to link coordinates: ``p_L = rotation @ p_S + pos``.
    ``kind`` is ``"patch4x4"``, ``"palm4x6"`` or ``"tip"``; ``source`` says where the numbers
    come from (``"hardware.md"`` or ``"geometry"`` where this model places it by geometry).
    """

    module: str
    module_id: str
    link: str
    kind: str
    pos: np.ndarray
    rotation: np.ndarray
    source: str = "hardware.md"


def _placements() -> dict[str, ModulePlacement]:
    out: dict[str, ModulePlacement] = {}
    ry90 = rpy(0, 90 * DEG, 0)
    for d, f in ((1, "index"), (2, "middle"), (3, "ring")):
        out[f"{f}_proximal_a"] = ModulePlacement(f"{f}_proximal_a", f"{d}0", link_name(f, 1), "patch4x4",
                                                 np.array([0.0108, -0.012, 0.021]), ry90)
        # the x1 patch is mounted rotated 180° about its normal (streams 16..01)
        out[f"{f}_proximal_b"] = ModulePlacement(f"{f}_proximal_b", f"{d}1", link_name(f, 1), "patch4x4",
                                                 np.array([0.0108, 0.012, 0.033]), rpy(0, -90 * DEG, 180 * DEG))
        out[f"{f}_middle"] = ModulePlacement(f"{f}_middle", f"{d}2", link_name(f, 2), "patch4x4",
                                             np.array([0.010, -0.012, 0.0445]), ry90)
        out[f"{f}_tip"] = ModulePlacement(f"{f}_tip", f"{d}3", link_name(f, 3), "tip",
                                          np.array([-0.013, 0.0, 0.016]), rpy(90 * DEG, 0, 90 * DEG))
    out["thumb_middle"] = ModulePlacement("thumb_middle", "01", link_name("thumb", 2), "patch4x4",
                                          np.array([0.011, -0.012, 0.023]), ry90)
    out["thumb_distal"] = ModulePlacement("thumb_distal", "02", link_name("thumb", 3), "patch4x4",
                                          np.array([0.011, -0.012, 0.021]), ry90)
    # hardware.md gives only z = 0.0315 and the rotation; x = −0.013 as on the other fingers puts
    # the curved tip on the finger's axis (its surface fit is centred 13 mm above the module origin)
    out["thumb_tip"] = ModulePlacement("thumb_tip", "03", link_name("thumb", 3), "tip",
                                       np.array([-0.013, 0.0, 0.0315]), rpy(90 * DEG, 0, 90 * DEG),
                                       source="geometry")
    # palm: module z out of the palm (+x), module x along palm +y, module y toward the fingers
    r_palm = rpy(90 * DEG, 0, 90 * DEG)
    for j, pos in ((1, (0.014, -0.021, -0.0204)), (2, (0.014, 0.021, -0.0204)), (3, (0.014, -0.021, -0.0515))):
        out[f"palm_{j}"] = ModulePlacement(f"palm_{j}", f"5{j}", "palm", "palm4x6", np.array(pos), r_palm,
                                           source="hardware.md (orientation by geometry)")
    return out


MODULE_PLACEMENTS: dict[str, ModulePlacement] = _placements()
#: the 18 modules in the tactile core's order (fingers a, b, middle, tip; thumb; palm)
MODULE_ORDER: tuple[str, ...] = tuple(
    [f"{f}_{p}" for f in ("index", "middle", "ring") for p in ("proximal_a", "proximal_b", "middle", "tip")]
    + ["thumb_middle", "thumb_distal", "thumb_tip", "palm_1", "palm_2", "palm_3"])
assert set(MODULE_ORDER) == set(MODULE_PLACEMENTS)
