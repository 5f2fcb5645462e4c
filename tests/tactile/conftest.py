"""Synthetic taxel arrays that do not depend on the XELA builders: an exactly symmetric flat
4×4 grid and a curved (cylindrical) array."""

import math

import numpy as np
import pytest
import torch

from copskin.tactile.geometry import SensorArray, frame_from_normal

PITCH = 4.6667e-3


def flat_grid(n: int = 4, pitch: float = PITCH) -> SensorArray:
    c = (np.arange(n) - (n - 1) / 2) * pitch
    xx, yy = np.meshgrid(c, c, indexing="xy")
    pos = np.stack([xx.ravel(), yy.ravel(), np.full(n * n, 4e-3)], -1)
    nrm = np.tile([0.0, 0.0, -1.0], (n * n, 1))
    return SensorArray.create("grid", pos, nrm, np.tile(np.eye(3), (n * n, 1, 1)), pitch=pitch)


def cylinder(radius: float = 0.014, rows: int = 5, cols: int = 5, pitch: float = 5e-3) -> SensorArray:
    """Taxels on a cylinder of axis y through the origin, angles ±60°, outward normal radial."""
    ang = np.linspace(-math.pi / 3, math.pi / 3, cols)
    ys = (np.arange(rows) - (rows - 1) / 2) * pitch
    pos, nrm = [], []
    for y in ys:
        for a in ang:
            out = np.array([math.sin(a), 0.0, math.cos(a)])
            pos.append(radius * out + np.array([0.0, y, 0.0]))
            nrm.append(-out)
    rot = [frame_from_normal(n) for n in nrm]
    return SensorArray.create("cylinder", pos, nrm, rot)


@pytest.fixture
def grid():
    return flat_grid()


@pytest.fixture
def curved():
    return cylinder()


@pytest.fixture
def gen():
    return torch.Generator().manual_seed(1234)
