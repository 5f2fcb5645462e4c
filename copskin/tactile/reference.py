"""A direct, per-frame numpy transcription of the paper's equations (slow on purpose).

It builds every ``M_i`` and the stacked system ``A f = b`` explicitly and solves
``(AᵀA + λ²I) f = Aᵀb`` with ``numpy.linalg.solve``, exactly as written in the paper, with the
same guards as :mod:`copskin.tactile.cop`. It is the independent check of the batched torch
implementation (tests) and the baseline of ``benchmarks/cop_throughput.py``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["paper_taxels_to_cop", "paper_cop_to_taxels"]


def _spread(p, positions, normals, sigma, delta):
    diff = positions - p
    d2 = np.einsum("nk,nk->n", diff, diff)
    d = np.sqrt(d2 + delta * delta)
    n = (normals / d[:, None]).sum(0)
    n = n / np.sqrt(n @ n + 1e-24)
    w = np.exp(-d2 / (2 * sigma * sigma))
    v = diff / d[:, None]
    u = w[:, None] * normals + (1 - w)[:, None] * v
    b = u / np.sqrt(np.einsum("nk,nk->n", u, u) + 1e-24)[:, None]
    P = np.eye(3) - np.outer(n, n)
    M = w[:, None, None] * (b[:, :, None] * n[None, None, :] + P[None])
    return M, n


def paper_cop_to_taxels(force, point, positions, normals, sigma, pitch):
    """``f_i = M_i f`` for one frame: ``force (3,)``, ``point (3,)`` → ``(N, 3)``."""
    M, _ = _spread(np.asarray(point), positions, normals, sigma, 1e-4 * pitch)
    return M @ np.asarray(force)


def paper_taxels_to_cop(forces, positions, normals, sigma, eps, lam, pitch):
    """``(force (3,), point (3,), normal (3,), active)`` for one frame ``forces (N, 3)``."""
    norms = np.linalg.norm(forces, axis=1)
    act = norms > eps
    if not act.any():
        z = np.zeros(3)
        return z, z, z, False
    p = (norms[act, None] * positions[act]).sum(0) / norms[act].sum()
    M, n = _spread(p, positions, normals, sigma, 1e-4 * pitch)
    A = M[act].reshape(-1, 3)
    b = forces[act].reshape(-1)
    f = np.linalg.solve(A.T @ A + lam * lam * np.eye(3), A.T @ b)
    return f, p, n, True
